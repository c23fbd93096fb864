"""Alembic, run from Python: upgrade a database and check that its schema is at head.

The revisions live in ``migrations/`` at the repository root; no ``alembic.ini`` is needed. The
embedded SQLite file is upgraded at start; any other database must be upgraded on purpose with
``coachable db upgrade``, so that a shared PostgreSQL is never migrated by surprise.
"""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine, create_engine

from server.db.engine import protect_sqlite_file

MIGRATIONS = Path(__file__).resolve().parents[2] / "migrations"


class SchemaNotCurrent(RuntimeError):
    """The database's schema is not at the latest revision."""


def alembic_config(url: str) -> Config:
    """An Alembic configuration for ``url`` with the repository's revisions."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.attributes["url"] = url
    return config


def head_revision() -> str:
    """The latest revision of the schema."""
    head = ScriptDirectory.from_config(alembic_config("")).get_current_head()
    if head is None:
        raise RuntimeError(f"no migrations found in {MIGRATIONS}")
    return head


def current_revision(engine: Engine) -> str | None:
    """The revision the database is at (None: never migrated)."""
    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def upgrade(url: str, revision: str = "head") -> None:
    """Migrate the database at ``url`` to ``revision`` (a new SQLite file is made private)."""
    protect_sqlite_file(url)
    command.upgrade(alembic_config(url), revision)


def prepare(url: str, embedded: bool) -> str:
    """Make sure the schema is at head: upgrade the embedded database, refuse any other.

    Returns the revision. Raises ``SchemaNotCurrent`` with the command that fixes it.
    """
    if embedded:
        upgrade(url)
    engine = create_engine(url)
    try:
        current = current_revision(engine)
    finally:
        engine.dispose()
    head = head_revision()
    if current != head:
        raise SchemaNotCurrent(
            f"the database schema is at {current or 'no revision'}, the server needs {head}; "
            "run `coachable db upgrade` (with the same DATABASE_URL) first"
        )
    return head
