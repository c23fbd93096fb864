"""The database connection: one engine, and one thread through which every query goes.

SQLite allows one writer at a time; a single database thread serialises the server's writes, so
"database is locked" cannot happen between them, and the event loop never waits on a query.
SQLite runs in WAL mode with ``synchronous=FULL``: a commit is on disk when it returns, which is
what lets the server acknowledge an interaction only after committing it.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import sessionmaker

T = TypeVar("T")


def make_engine(url: str) -> Engine:
    """An engine for ``url``; SQLite files get WAL, full sync, foreign keys and a busy timeout."""
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=FULL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.close()

        return engine
    return create_engine(url, pool_pre_ping=True)


class Database:
    """The engine and the database thread; ``await db.run(fn, ...)`` runs ``fn(session, ...)``."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.engine = make_engine(url)
        self.sessions = sessionmaker(self.engine, expire_on_commit=False)
        self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="coachable-db")

    def call(self, fn: Callable[..., T], *args: Any) -> T:
        """Run ``fn(session, *args)`` in a transaction here and now; commits on success."""
        with self.sessions() as session, session.begin():
            return fn(session, *args)

    async def run(self, fn: Callable[..., T], *args: Any) -> T:
        """Run ``fn(session, *args)`` in a transaction on the database thread."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._thread, self.call, fn, *args)

    def close(self) -> None:
        """Finish queued work and release the connections."""
        self._thread.shutdown(wait=True)
        self.engine.dispose()
