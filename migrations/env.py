"""Alembic's environment: the URL comes from the caller (``server.db.migrate``), the models
give the target metadata."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from alembic import context
from sqlalchemy import create_engine, pool

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from server.db.models import Base, RowId, UTCDateTime  # noqa: E402

config = context.config
url = config.attributes.get("url") or config.get_main_option("sqlalchemy.url")


def render_item(kind: str, obj: Any, _context: Any) -> str | bool:
    """Revisions name plain SQLAlchemy types: ``UTCDateTime`` and ``RowId`` are a timezone-aware
    ``DateTime`` and an ``Integer`` to the database (what they add happens in Python)."""
    if kind == "type" and isinstance(obj, UTCDateTime):
        return "sa.DateTime(timezone=True)"
    if kind == "type" and isinstance(obj, RowId):
        return "sa.Integer()"
    return False


def run_offline() -> None:
    """Write the SQL instead of running it."""
    context.configure(
        url=url,
        target_metadata=Base.metadata,
        literal_binds=True,
        render_as_batch=url.startswith("sqlite"),
        render_item=render_item,
    )
    with context.begin_transaction():
        context.run_migrations()


def run_online() -> None:
    """Connect and migrate."""
    engine = create_engine(url, poolclass=pool.NullPool)
    with engine.connect() as connection:
        context.configure(
            connection=connection,
            target_metadata=Base.metadata,
            render_as_batch=connection.dialect.name == "sqlite",
            render_item=render_item,
        )
        with context.begin_transaction():
            context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    run_offline()
else:
    run_online()
