"""The database rows a live session writes: steps, the end of each episode, events.

Steps go to the shared step writer, which inserts them in batches; an episode's end and the
run's frame and clock figures are written when the episode is over; an event is committed on
its own, before it is acknowledged, and tried again while the database refuses.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable
from typing import Any

from server.db.engine import Database, StorageError
from server.live import store
from server.live.clock import ClockSync
from server.live.status import EpisodeState, RunPlan
from server.live.worker_api import EpisodeSummary, StepRow
from server.live.writer import StepWriter

log = logging.getLogger(__name__)


class Recorder:
    """The rows of one session."""

    def __init__(
        self, key: str, participant_id: int, db: Database, writer: StepWriter, retry: float
    ) -> None:
        self.key = key
        self.participant_id = participant_id
        self.db = db
        self.writer = writer
        self.retry = retry
        """Seconds between tries of an event the database refused (the writer's interval)."""

    def step(self, ep: EpisodeState, step: StepRow) -> None:
        """Queue an executed step's row, with when its first frame was due, sent and shown."""
        first = ep.screen.first_frame(step.index)
        row = {
            "episode_id": ep.episode_id,
            **vars(step),
            "frame_seq": first.seq if first else None,
            "t_due": ep.due.get(step.index, step.t_planned),
            "t_sent": first.t_sent if first else step.t_planned,
            "t_shown": first.t_shown if first else None,
            "t_shown_browser": first.t_browser if first else None,
        }
        ep.rows.add(step.index)
        self.writer.add(row)

    def shown(self, ep: EpisodeState, step: int, t: float, t_browser: float) -> None:
        """Step ``step``'s row, queued already, gets its measured paint time."""
        if step in ep.rows:
            self.writer.shown(ep.episode_id, step, t, t_browser)

    async def episode_end(
        self,
        plan: RunPlan,
        ep: EpisodeState,
        end: EpisodeSummary,
        counted: bool,
        t: float,
        sync: ClockSync | None,
    ) -> None:
        """Store how an episode ended, its frames and the page's clock figures."""
        await self.writer.flush()
        screen, counts = ep.screen, end.counts
        values = {
            "outcome": end.outcome,
            "ret": end.ret,
            "steps": end.steps,
            "success": end.success,
            "reset": end.outcome == "reset",
            "finished_early": end.outcome == "finished",
            "counted": counted,
            "feedback": counts.get("feedback", 0),
            "advice": counts.get("advice", 0),
            "vetoes": counts.get("veto", 0),
            "refused": counts.get("refused", 0),
            "pauses": ep.pauses,
            "rate_limited": ep.rate_limited,
            "frames_sent": screen.sent,
            "frames_shown": screen.shown,
            "frames_dropped": screen.dropped,
            "lateness_p50": ep.lateness["p50"],
            "lateness_p99": ep.lateness["p99"],
            "lateness_max": ep.lateness["max"],
            "reanchors": ep.reanchors,
            "t_ended": t,
        }
        await self.db.run(store.end_episode, ep.episode_id, values)
        await self.db.run(
            store.add_frames,
            self.participant_id,
            plan.run_id,
            screen.sent,
            screen.shown,
            screen.dropped,
        )
        if sync is not None and sync.synced:
            clock = {
                "clock_offset": sync.offset(),
                "rtt_min": sync.rtt_min,
                "clock_drift_ppm": sync.drift_ppm,
            }
            await self.db.run(store.record_clock, plan.run_id, clock)

    async def event(
        self, row: dict[str, Any], tell: Callable[[StorageError], Awaitable[None]]
    ) -> None:
        """Commit an event's row. The worker has taken the event, so it is never dropped:
        while the database refuses, ``tell`` is called once and the row tried again every
        ``retry`` seconds."""
        told = False
        while True:
            try:
                await self.db.run(store.add_interaction, row)
                return
            except StorageError as err:
                if not told:
                    told = True
                    log.error("%s: event %r not stored yet: %s", self.key, row["client_id"], err)
                    await tell(err)
            await asyncio.sleep(self.retry)
