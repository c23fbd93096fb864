"""The database connection: one engine, and one thread through which every query goes.

SQLite allows one writer at a time; a single database thread serialises the server's writes, so
"database is locked" cannot happen between them, and the event loop never waits on a query.
SQLite runs in WAL mode with ``synchronous=FULL``: a commit is on disk when it returns, which is
what lets the server acknowledge an interaction only after committing it.

The file holds the participants' data, so it is created readable by the server's user only
(0600), and so are the WAL and shared-memory files SQLite creates beside it (it gives them the
database file's mode); an older file's are set to 0600 when it is opened. ``secure_delete``
overwrites deleted rows with zeros, and a withdrawal truncates the WAL afterwards
(``checkpoint``), so a withdrawn participant's data is not left in the file's free pages.

Another process may still hold the lock (a backup, a researcher's query). SQLite waits
``busy_timeout`` seconds for it; a transaction that still fails because of a lock or a conflict
was rolled back whole, so it is safe to run again and is retried ``retries`` times with
backoff. Whatever fails for good comes out of ``Database.run`` as a ``StorageError`` whose
``code`` the page can be told; nothing of that transaction is stored.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
import os
import sqlite3
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import sessionmaker

T = TypeVar("T")

log = logging.getLogger(__name__)

_TRANSIENT_SQLITE = {sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED}
_TRANSIENT_SQLSTATE = {"40001", "40P01", "55P03"}
"""PostgreSQL: serialization failure, deadlock detected, lock not available."""


class StorageError(RuntimeError):
    """A transaction the database did not commit; ``code`` is ``storage_busy`` (a lock held
    too long) or ``storage_failed`` (disk full, I/O error, connection lost)."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def is_transient(err: OperationalError) -> bool:
    """True for a failure that rolled the whole transaction back and may pass: a lock or a
    conflict with another writer."""
    orig = err.orig
    code = getattr(orig, "sqlite_errorcode", None)
    if code is not None:
        return code & 0xFF in _TRANSIENT_SQLITE  # extended codes, e.g. SQLITE_BUSY_SNAPSHOT
    if getattr(orig, "sqlstate", None) in _TRANSIENT_SQLSTATE:
        return True
    text = str(orig).lower()
    return "database is locked" in text or "database table is locked" in text


def storage_error(err: OperationalError) -> StorageError:
    """The ``StorageError`` a page is told about for ``err``."""
    reason = str(err.orig).strip() or type(err.orig).__name__
    if is_transient(err):
        return StorageError("storage_busy", f"the database is busy ({reason}); nothing was stored")
    return StorageError("storage_failed", f"the database refused a write ({reason})")


def backoff(retries: int, first: float = 0.05, cap: float = 1.0) -> list[float]:
    """Seconds to wait before each retry: doubling from ``first``, at most ``cap``."""
    return [min(cap, first * 2**i) for i in range(retries)]


json_document = functools.partial(json.dumps, allow_nan=False)
"""JSON columns hold standard JSON on every database: PostgreSQL cannot store NaN or infinity
in a JSON value, so SQLite refuses them too (``ValueError``) rather than keep what the other
could not."""


SQLITE_SIDE_FILES = ("", "-wal", "-shm", "-journal")
"""The database file and the files SQLite keeps beside it."""
PRIVATE_MODE = 0o600


def sqlite_file(url: str) -> Path | None:
    """The file of a SQLite ``url``; None for another database or an in-memory one."""
    if not url.startswith("sqlite"):
        return None
    from sqlalchemy.engine import make_url

    name = make_url(url).database
    return None if not name or name == ":memory:" else Path(name)


def protect_sqlite_file(url: str) -> None:
    """Create the SQLite file of ``url`` readable by its owner only, or make an existing one
    and its WAL, shared-memory and journal files so (another database: nothing)."""
    path = sqlite_file(url)
    if path is None:
        return
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        # An empty file is a valid new database; O_EXCL: never open one that appeared meanwhile.
        with contextlib.suppress(FileExistsError):
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, PRIVATE_MODE))
    for suffix in SQLITE_SIDE_FILES:
        side = path.with_name(path.name + suffix)
        with contextlib.suppress(FileNotFoundError):
            if side.stat().st_mode & 0o777 != PRIVATE_MODE:
                os.chmod(side, PRIVATE_MODE)


def make_engine(url: str, busy_timeout: float = 10.0) -> Engine:
    """An engine for ``url``; SQLite files get WAL, full sync, foreign keys, ``secure_delete``,
    a busy timeout of ``busy_timeout`` seconds and mode 0600."""
    if url.startswith("sqlite"):
        protect_sqlite_file(url)
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "timeout": busy_timeout},
            json_serializer=json_document,
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=FULL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA secure_delete=ON")
            cursor.execute(f"PRAGMA busy_timeout={round(busy_timeout * 1000)}")
            cursor.close()

        return engine
    return create_engine(url, pool_pre_ping=True, json_serializer=json_document)


class Database:
    """The engine and the database thread; ``await db.run(fn, ...)`` runs ``fn(session, ...)``."""

    def __init__(self, url: str, busy_timeout: float = 10.0, retries: int = 2) -> None:
        self.url = url
        self.engine = make_engine(url, busy_timeout)
        self.sessions = sessionmaker(self.engine, expire_on_commit=False)
        self.retry_delays = backoff(retries)
        self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="coachable-db")

    def call(self, fn: Callable[..., T], *args: Any) -> T:
        """Run ``fn(session, *args)`` in a transaction here and now; commits on success."""
        with self.sessions() as session, session.begin():
            return fn(session, *args)

    async def run(self, fn: Callable[..., T], *args: Any) -> T:
        """Run ``fn(session, *args)`` in a transaction on the database thread.

        ``fn`` touches nothing but the session, so a transaction rolled back by a lock or a
        conflict is run again (after each of ``retry_delays``). A caller that is cancelled
        does not cancel its transaction: once handed over, it is carried out. Raises
        ``StorageError`` when the database does not commit.
        """
        loop = asyncio.get_running_loop()
        delays = iter(self.retry_delays)
        attempt = 0
        while True:
            job = loop.run_in_executor(self._thread, self.call, fn, *args)
            try:
                return await asyncio.shield(job)
            except asyncio.CancelledError:
                job.add_done_callback(_report_abandoned)
                raise
            except OperationalError as err:
                delay = next(delays, None) if is_transient(err) else None
                if delay is None:
                    raise storage_error(err) from err
                attempt += 1
                log.warning("database busy (%s); retry %d in %.2f s", err.orig, attempt, delay)
                await asyncio.sleep(delay)

    def checkpoint(self) -> None:
        """Copy the WAL into the SQLite file and truncate it to zero bytes, so that rows just
        deleted (with ``secure_delete``: zeroed) are nowhere else; nothing on another database.

        Waits for readers: the server's own connections are idle between transactions.
        """
        if not self.url.startswith("sqlite"):
            return
        with self.engine.connect() as connection:
            busy, _, _ = connection.execute(text("PRAGMA wal_checkpoint(TRUNCATE)")).one()
        if busy:
            log.warning("the WAL could not be truncated: another connection reads the database")

    async def run_checkpoint(self) -> None:
        """``checkpoint`` on the database thread, after the transactions queued before it."""
        await asyncio.get_running_loop().run_in_executor(self._thread, self.checkpoint)

    def close(self) -> None:
        """Finish queued work and release the connections."""
        self._thread.shutdown(wait=True)
        self.engine.dispose()


def _report_abandoned(job: asyncio.Future[Any]) -> None:
    # The caller was cancelled while its transaction ran; a failure must still be heard of.
    if not job.cancelled() and job.exception() is not None:
        log.error("a transaction whose caller had stopped failed: %s", job.exception())
