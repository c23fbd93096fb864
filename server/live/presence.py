"""Which server process holds which live session, for every process on the database to read.

Each process keeps one ``live_process`` row (its id, host and pid, the address the other
processes reach it on, when it started, its last heartbeat) and one ``live_presence`` row per
live session it holds (the participant and the monitor's figures). A background task rewrites
them every ``presence_interval_s`` in one transaction, which also reads the other processes'
rows; a clean shutdown deletes them. A process whose heartbeat is older than
``presence_stale_s`` was killed or hangs: its rows are ignored, and purged after
``PURGE_AFTER`` stale periods by whichever process beats next.

While no other process is live, nobody reads the figures: a process then publishes only which
participants it holds (for the withdrawal's check), and the figures from the heartbeat after it
first sees another process.

The table logic is plain ``Session`` functions with the time as an argument; ``Presence`` runs
them on the database thread (``Database.run``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import secrets
import socket
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any

from sqlalchemy import delete, insert, select, update
from sqlalchemy.orm import Session

from server.db.engine import Database, StorageError
from server.db.models import LivePresence, LiveProcess
from server.settings import Settings

log = logging.getLogger(__name__)

PURGE_AFTER = 12
"""Stale periods after which a silent process's rows are deleted (a minute by default)."""


@dataclass(frozen=True)
class ProcessInfo:
    """One server process as the others see it."""

    id: str
    host: str
    pid: int
    address: str
    """Its internal URL, e.g. ``http://127.0.0.1:8001``."""
    started: float

    @property
    def name(self) -> str:
        """How the dashboard names the process: its address, then host and pid."""
        where = self.address.split("://", 1)[-1]
        return f"{where} ({self.host}, pid {self.pid})"

    def public(self) -> dict[str, Any]:
        """The process as the monitor's JSON shows it."""
        return {**asdict(self), "name": self.name}


@dataclass(frozen=True)
class RemoteSession:
    """A live session of another process, as of that process's last heartbeat."""

    participant_id: int
    figures: dict[str, Any]
    updated: float
    process: ProcessInfo
    heartbeat: float


def internal_address(settings: Settings) -> str:
    """The URL the other processes reach this one on (``internal_url``, else host and port)."""
    if settings.internal_url:
        return settings.internal_url.rstrip("/")
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::", "") else settings.host
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{settings.port}"


def this_process(settings: Settings, now: float) -> ProcessInfo:
    """A new identity for the running process."""
    return ProcessInfo(
        id=secrets.token_hex(8),
        host=socket.gethostname()[:255],
        pid=os.getpid(),
        address=internal_address(settings),
        started=now,
    )


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None (JSON columns refuse them)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


# -- the table ------------------------------------------------------------------------------------


def _process(row: LiveProcess) -> ProcessInfo:
    return ProcessInfo(row.id, row.host, row.pid, row.address, row.started)


def beat(
    session: Session,
    me: ProcessInfo,
    figures: dict[int, dict[str, Any]],
    now: float,
    stale_after: float,
) -> list[RemoteSession]:
    """One heartbeat: this process's row and its sessions' rows as of ``now``; the live
    sessions of the other processes whose heartbeat is fresh.

    The process row is made again if it went missing (purged while this process hung).
    """
    fresh = session.execute(
        update(LiveProcess).where(LiveProcess.id == me.id).values(heartbeat=now)
    )
    if fresh.rowcount == 0:
        session.execute(insert(LiveProcess).values(**asdict(me), heartbeat=now))
    session.execute(delete(LivePresence).where(LivePresence.process_id == me.id))
    if figures:
        session.execute(
            insert(LivePresence),
            [
                {"process_id": me.id, "participant_id": pid, "figures": finite(f), "updated": now}
                for pid, f in figures.items()
            ],
        )
    purge = select(LiveProcess.id).where(LiveProcess.heartbeat < now - PURGE_AFTER * stale_after)
    session.execute(delete(LivePresence).where(LivePresence.process_id.in_(purge)))
    session.execute(
        delete(LiveProcess).where(LiveProcess.heartbeat < now - PURGE_AFTER * stale_after)
    )
    return sessions_elsewhere(session, me.id, now - stale_after)


def others_live(session: Session, me: str, fresh_since: float) -> bool:
    """True when a process other than ``me`` beat at ``fresh_since`` or later."""
    other = session.scalar(
        select(LiveProcess.id)
        .where(LiveProcess.id != me, LiveProcess.heartbeat >= fresh_since)
        .limit(1)
    )
    return other is not None


def beat_and_look(
    session: Session,
    me: ProcessInfo,
    figures: dict[int, dict[str, Any]],
    now: float,
    stale_after: float,
) -> tuple[list[RemoteSession], bool]:
    """``beat``, and whether any other process is live (its figures are then worth writing)."""
    seen = beat(session, me, figures, now, stale_after)
    return seen, others_live(session, me.id, now - stale_after)


def sessions_elsewhere(
    session: Session, me: str | None, fresh_since: float, participant_id: int | None = None
) -> list[RemoteSession]:
    """The live sessions of processes other than ``me`` that beat at ``fresh_since`` or later
    (of one participant if given), newest first."""
    query = (
        select(LivePresence, LiveProcess)
        .join(LiveProcess, LiveProcess.id == LivePresence.process_id)
        .where(LiveProcess.heartbeat >= fresh_since)
        .order_by(LivePresence.updated.desc())
    )
    if me is not None:
        query = query.where(LiveProcess.id != me)
    if participant_id is not None:
        query = query.where(LivePresence.participant_id == participant_id)
    return [
        RemoteSession(p.participant_id, p.figures, p.updated, _process(proc), proc.heartbeat)
        for p, proc in session.execute(query)
    ]


def leave(session: Session, process_id: str) -> None:
    """Delete the rows of a process that stops."""
    session.execute(delete(LivePresence).where(LivePresence.process_id == process_id))
    session.execute(delete(LiveProcess).where(LiveProcess.id == process_id))


# -- the heartbeat task ---------------------------------------------------------------------------


class Presence:
    """This process's heartbeat, and what the last one saw of the other processes."""

    def __init__(
        self,
        db: Database,
        me: ProcessInfo,
        figures: Callable[[], dict[int, dict[str, Any]]],
        clock: Callable[[], float],
        interval: float,
        stale_after: float,
        holding: Callable[[], Iterable[int]] | None = None,
    ) -> None:
        self.db = db
        self.me = me
        self.figures = figures
        """The monitor's figures of this process's live sessions, by participant."""
        self.holding = holding
        """The participants whose sessions this process holds (None: those ``figures`` names)."""
        self.others = False
        """Whether another process was live at the last heartbeat."""
        self.clock = clock
        self.interval = interval
        self.stale_after = stale_after
        self.elsewhere: dict[int, RemoteSession] = {}
        """Each participant another live process holds, as of the last heartbeat."""
        self._task: asyncio.Task[None] | None = None

    @classmethod
    def of(
        cls,
        settings: Settings,
        db: Database,
        clock: Callable[[], float],
        figures: Callable[[], dict[int, dict[str, Any]]],
        holding: Callable[[], Iterable[int]] | None = None,
    ) -> Presence:
        """The presence of the process that runs with ``settings``."""
        me = this_process(settings, clock())
        interval, stale = settings.presence_interval_s, settings.presence_stale_s
        return cls(db, me, figures, clock, interval, stale, holding)

    def published(self) -> dict[int, dict[str, Any]]:
        """What this heartbeat writes: the figures while another process may show them, else
        only the participants held (computing every session's figures costs the event loop)."""
        if self.others or self.holding is None:
            return self.figures()
        return {pid: {} for pid in self.holding()}

    async def beat_once(self) -> None:
        """Write one heartbeat and read the other processes' sessions."""
        now = self.clock()
        seen, self.others = await self.db.run(
            beat_and_look, self.me, self.published(), now, self.stale_after
        )
        elsewhere: dict[int, RemoteSession] = {}
        for remote in seen:  # newest first: a participant who moved is where they went last
            elsewhere.setdefault(remote.participant_id, remote)
        self.elsewhere = elsewhere

    def holder(self, participant_id: int) -> RemoteSession | None:
        """The other process that holds the participant's session, if its heartbeat is fresh."""
        remote = self.elsewhere.get(participant_id)
        if remote is None or remote.heartbeat < self.clock() - self.stale_after:
            return None
        return remote

    async def start(self) -> None:
        """Announce the process (the first heartbeat) and keep beating in the background."""
        await self.beat_once()
        self._task = asyncio.create_task(self._run(), name="presence")

    async def _run(self) -> None:
        while True:
            await asyncio.sleep(self.interval)
            try:
                await self.beat_once()
            except StorageError as err:
                log.warning("heartbeat not written: %s", err.message)
            except Exception:
                log.exception("heartbeat failed")

    async def close(self) -> None:
        """Stop beating and delete this process's rows."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        try:
            await self.db.run(leave, self.me.id)
        except StorageError as err:
            log.warning("this process's heartbeat rows were not deleted: %s", err.message)
