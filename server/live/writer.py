"""The step writer: every session's steps, written in batches off the event loop.

A step row is queued when its action executes; the writer inserts the queued rows of all
sessions in one transaction at least every ``interval`` seconds (at most one), and whenever a
session flushes at an episode's end. A browser's report that a frame was painted usually
arrives before the step's row is written and is folded into it; a later one becomes an update.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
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


_INSERT = insert(Step.__table__)
"""The step rows' insert, on the table itself: the ORM's bulk insert does per-row work that a
batch of plain rows does not need."""


def _write(session: Session, rows: list[dict[str, Any]], shown: list[dict[str, Any]]) -> None:
    connection = session.connection()
    if rows:
        connection.execute(_INSERT, rows)
    if shown:
        connection.execute(_SHOWN, shown)


class StepWriter:
    """Queues step rows and painted times; a background task writes them in batches.

    A queued row leaves the queue only when its batch is committed: a batch that fails goes
    back and is written with the next one (every ``interval`` seconds while the failure lasts),
    and a batch whose caller is cancelled (the server stopping) is still carried out.
    """

    def __init__(self, db: Database, interval: float = 1.0) -> None:
        self.db = db
        self.interval = interval
        self._rows: dict[tuple[int, int], dict[str, Any]] = {}
        self._shown: list[dict[str, Any]] = []
        self._lock = asyncio.Lock()
        self._stop = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self.rows_written = 0
        self.batches = 0
        self.failures = 0
        """Batches that failed in a row (0 once one is committed)."""

    @property
    def queued(self) -> int:
        """Step rows waiting to be written."""
        return len(self._rows)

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
        """Write everything queued so far; returns when it is committed (or raises, the rows
        queued again)."""
        async with self._lock:
            rows, self._rows = list(self._rows.values()), {}
            shown, self._shown = self._shown, []
            if not rows and not shown:
                return
            write = asyncio.ensure_future(self.db.run(_write, rows, shown))
            write.add_done_callback(functools.partial(self._settle, rows, shown))
            try:
                await asyncio.shield(write)
            except asyncio.CancelledError:
                # The caller stops, the write goes on; the lock is held until it has ended so
                # that the next flush finds its rows committed or back in the queue.
                await asyncio.wait([write])
                raise

    def _settle(
        self, rows: list[dict[str, Any]], shown: list[dict[str, Any]], write: asyncio.Task[None]
    ) -> None:
        error = None if write.cancelled() else write.exception()
        if write.cancelled() or error is not None:
            # Back in front of what was queued meanwhile, so the rows keep their order.
            self._rows = {(r["episode_id"], r["index"]): r for r in rows} | self._rows
            self._shown[:0] = shown
            self.failures += 1
            if self.failures == 1:
                log.error(
                    "writing %d step rows failed (%s); they stay queued, retried every %.1f s",
                    len(self._rows),
                    error or "cancelled",
                    self.interval,
                )
            return
        if self.failures:
            log.warning("step rows written again after %d failed attempts", self.failures)
        self.failures = 0
        self.rows_written += len(rows)
        self.batches += 1

    async def _loop(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), self.interval)
            with contextlib.suppress(Exception):  # reported by _settle; the rows wait
                await self.flush()

    def start(self) -> None:
        """Start the periodic batch writes."""
        self._stop.clear()
        self._task = asyncio.create_task(self._loop(), name="step-writer")

    async def close(self, attempts: int = 3) -> None:
        """Stop the periodic writes and write what is left (``attempts`` tries at most)."""
        self._stop.set()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for attempt in range(attempts):
            with contextlib.suppress(Exception):  # reported by _settle
                await self.flush()
                return
            if attempt + 1 < attempts:
                await asyncio.sleep(self.interval)
        log.error("%d step rows could not be written before stopping", self.queued)
