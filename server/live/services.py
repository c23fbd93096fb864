"""What the live sessions of one server process share: settings, database, workers, clock."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from server.db.engine import Database
from server.live.clock import ServerClock
from server.live.workers import WorkerPool
from server.live.writer import StepWriter
from server.settings import Settings


@dataclass(frozen=True)
class LiveServices:
    """What the sessions of one server process share."""

    settings: Settings
    db: Database
    pool: WorkerPool
    writer: StepWriter
    clock: ServerClock
    run_ended: Callable[[], None]
    """Called after a run's end is stored (its evaluation is queued then)."""
    ended: Callable[[Any], None]
    """Called with a session whose task is over."""
