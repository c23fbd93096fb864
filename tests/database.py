"""The database of a test's server: a SQLite file, or a PostgreSQL database of its own.

Without ``COACHABLE_TEST_DATABASE_URL`` a test's server uses the embedded SQLite file at the
path the test names. With it (``scripts/postgres-test.sh`` sets it to a throwaway cluster on
loopback), the same path names a fresh database on that PostgreSQL server instead: created on
first use, migrated as ``coachable db upgrade`` does, the same database for the same path (a
restarted server finds its data), and dropped when the test module is done with it.
"""

from __future__ import annotations

import itertools
import os
import secrets
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, make_url, pool, text

from server.db.migrate import upgrade

SERVER_URL = os.environ.get("COACHABLE_TEST_DATABASE_URL") or None
"""A database on the PostgreSQL server the tests may use (its role may create databases)."""
ON_POSTGRES = SERVER_URL is not None
SQLITE_ONLY = "about the embedded SQLite file, which a PostgreSQL run does not use"
"""Why a test marked ``sqlite_only`` is skipped on PostgreSQL."""

_run = secrets.token_hex(3)
_numbers = itertools.count(1)
_databases: dict[Path, str] = {}
"""The PostgreSQL database behind each path a test named, in the order they were made."""
_admin: Engine | None = None


def _server() -> Engine:
    """A connection to the PostgreSQL server's own database, for CREATE and DROP DATABASE."""
    global _admin
    if _admin is None:
        _admin = create_engine(SERVER_URL, isolation_level="AUTOCOMMIT", poolclass=pool.NullPool)
    return _admin


def _url_of(name: str) -> str:
    """The URL of database ``name`` on the PostgreSQL server."""
    return make_url(SERVER_URL).set(database=name).render_as_string(hide_password=False)


def _create(path: Path) -> str:
    """A new, empty database for ``path`` on the PostgreSQL server; its URL."""
    name = f"coachable_test_{_run}_{next(_numbers)}"
    with _server().connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    _databases[path] = name
    return _url_of(name)


def database_url(path: Path, *, migrate: bool = True) -> str:
    """The URL of the database a test names by ``path``, at the latest schema if ``migrate``.

    SQLite: the file ``path``. PostgreSQL: the database made for ``path``, a new one on the
    first call (left empty when ``migrate`` is false, as a database no one upgraded yet).
    """
    if not ON_POSTGRES:
        url = f"sqlite:///{path}"
    elif path in _databases:
        url = _url_of(_databases[path])
    else:
        url = _create(path)
    if migrate:
        upgrade(url)
    return url


def database_settings(path: Path) -> dict[str, Any]:
    """The ``Settings`` fields that point a test's server at its database for ``path``.

    SQLite: ``db_path``, the embedded default a lab machine runs (the app migrates it itself).
    PostgreSQL: ``database_url`` of a migrated database, as a deployment runs it.
    """
    if not ON_POSTGRES:
        return {"db_path": path}
    return {"database_url": database_url(path)}


def database_arg(path: Path) -> str:
    """What a test passes to a command's ``--db``: the SQLite file, or its database's URL."""
    return database_url(path) if ON_POSTGRES else str(path)


def drop_databases(in_use_too: bool = False) -> None:
    """Drop the test databases no one is connected to (every one if ``in_use_too``)."""
    if not _databases:
        return
    with _server().connect() as connection:
        for path, name in list(_databases.items()):
            connected = connection.scalar(
                text("SELECT count(*) FROM pg_stat_activity WHERE datname = :name"),
                {"name": name},
            )
            if connected and not in_use_too:
                continue  # a server of a wider scope still runs on it
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
            del _databases[path]
