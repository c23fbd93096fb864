"""The step writer: every session's steps, written in batches off the event loop.

A step row is queued when its action executes; the writer inserts the queued rows of all
sessions in one transaction at least every ``interval`` seconds (at most one), and whenever a
session flushes at an episode's end. A browser's report that a frame was painted usually
arrives before the step's row is written and is folded into it; a later one becomes an update.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

from sqlalchemy import bindparam, insert, update
from sqlalchemy.orm import Session

from server.db.engine import Database
from server.db.models import Step

log = logging.getLogger(__name__)

_SHOWN = (
    update(Step)
    .where(Step.episode_id == bindparam("e_id"), Step.index == bindparam("e_index"))
    .values(t_shown=bindparam("e_shown"), t_shown_browser=bindparam("e_browser"))
)


def _write(session: Session, rows: list[dict[str, Any]], shown: list[dict[str, Any]]) -> None:
    if rows:
        session.execute(insert(Step), rows)
    if shown:
        session.connection().execute(_SHOWN, shown)


class StepWriter:
    """Queues step rows and painted times; a background task writes them in batches."""

    def __init__(self, db: Database, interval: float = 1.0) -> None:
        self.db = db
        self.interval = interval
        self._rows: dict[tuple[int, int], dict[str, Any]] = {}
        self._shown: list[dict[str, Any]] = []
        self._lock = asyncio.Lock()
        self._task: asyncio.Task[None] | None = None
        self.rows_written = 0
        self.batches = 0

    def add(self, row: dict[str, Any]) -> None:
        """Queue one step row (``episode_id`` and ``index`` identify it)."""
        self._rows[(row["episode_id"], row["index"])] = row

    def shown(self, episode_id: int, index: int, t_shown: float, t_browser: float) -> None:
        """Step ``index`` of ``episode_id`` was painted: into its queued row, or an update."""
        row = self._rows.get((episode_id, index))
        if row is not None:
            row["t_shown"], row["t_shown_browser"] = t_shown, t_browser
        else:
            self._shown.append(
                {"e_id": episode_id, "e_index": index, "e_shown": t_shown, "e_browser": t_browser}
            )

    async def flush(self) -> None:
        """Write everything queued so far; returns when it is committed."""
        async with self._lock:
            rows, self._rows = list(self._rows.values()), {}
            shown, self._shown = self._shown, []
            if not rows and not shown:
                return
            try:
                await self.db.run(_write, rows, shown)
            except Exception:
                # Keep the rows for the next attempt rather than lose them.
                for row in rows:
                    self._rows.setdefault((row["episode_id"], row["index"]), row)
                self._shown[:0] = shown
                raise
            self.rows_written += len(rows)
            self.batches += 1

    async def _loop(self) -> None:
        while True:
            await asyncio.sleep(self.interval)
            try:
                await self.flush()
            except Exception:
                log.exception("writing steps failed; retrying in %.1f s", self.interval)

    def start(self) -> None:
        """Start the periodic batch writes."""
        self._task = asyncio.create_task(self._loop(), name="step-writer")

    async def close(self) -> None:
        """Stop the periodic writes and write what is left."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        await self.flush()
