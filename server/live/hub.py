"""The live sessions of one server process, and what they share: database, workers, writer."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

from server.db.engine import Database
from server.live.clock import ServerClock
from server.live.connection import Connection
from server.live.protocol import Hello
from server.live.services import LiveServices
from server.live.session import LiveSession
from server.live.status import LiveParticipant
from server.live.workers import WorkerPool
from server.live.writer import StepWriter
from server.settings import Settings

log = logging.getLogger(__name__)


class LiveHub:
    """One live session per participant; a page that returns finds its session here."""

    def __init__(
        self,
        settings: Settings,
        db: Database,
        pool: WorkerPool,
        writer: StepWriter,
        clock: ServerClock,
        run_ended: Callable[[], None] = lambda: None,
    ) -> None:
        self.settings = settings
        self.db = db
        self.pool = pool
        self.writer = writer
        self.clock = clock
        self.services = LiveServices(settings, db, pool, writer, clock, run_ended, self.forget)
        self.sessions: dict[int, LiveSession] = {}

    async def attach(
        self, participant: LiveParticipant, conn: Connection, hello: Hello
    ) -> LiveSession:
        """Attach a page to the participant's session, starting one if there is none."""
        session = self.sessions.get(participant.id)
        if session is not None and (
            session.task is None
            or session.task.done()
            or session.condition.id != participant.condition.id
        ):
            session = None
        if session is None:
            session = LiveSession(self.services, participant)
            self.sessions[participant.id] = session
            await session.attach(conn, hello)
            session.start()
        else:
            await session.attach(conn, hello)
        return session

    def detach(self, session: LiveSession, conn: Connection) -> None:
        """A page went away."""
        session.detach(conn)

    def forget(self, session: LiveSession) -> None:
        """A session's task ended."""
        if self.sessions.get(session.participant.id) is session:
            del self.sessions[session.participant.id]

    async def close(self, settle: float = 5.0) -> None:
        """Stop every session (their runs resume from checkpoints after a restart).

        A session stopped while its worker executes a step still queues the step's row, and
        events already taken are committed and acknowledged (``settle`` seconds at most):
        what was executed is stored before the writer's last flush.
        """
        sessions = list(self.sessions.values())
        tasks = [s.task for s in sessions if s.task is not None]
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        events = {t for s in sessions for t in s.events_in_flight}
        if events:
            _, pending = await asyncio.wait(events, timeout=settle)
            for task in pending:
                task.cancel()
            if pending:
                log.error(
                    "%d events were still waiting to be stored when the server stopped",
                    len(pending),
                )
