"""``coachable serve``: the study server, with its database migrated and the demo study seeded."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from server.settings import Settings

if TYPE_CHECKING:
    from server.db.engine import Database


def add_database_option(parser: argparse.ArgumentParser) -> None:
    """``--db``, which every command that opens the database takes."""
    parser.add_argument(
        "--db",
        default=None,
        help="the SQLite file (default: ./coachable.db), or a database URL such as "
        "postgresql://user@host/coachable (also: DATABASE_URL)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable serve``."""
    parser.add_argument("--host", default=None, help="address to listen on (default: 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="port to listen on (default: 8000)")
    add_database_option(parser)
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes for the live sessions (default: one per core)",
    )


@contextlib.contextmanager
def study_database(settings: Settings) -> Iterator[Database]:
    """The study database of ``settings``, migrated first if it is the embedded file; closed
    at the end."""
    from server.db.engine import Database
    from server.db.migrate import prepare

    prepare(settings.url, settings.embedded)
    db = Database(settings.url)
    try:
        yield db
    finally:
        db.close()


def settings_from(args: argparse.Namespace) -> Settings:
    """The settings: environment and ``.env`` first, the command line over them."""
    overrides: dict[str, object] = {}
    if getattr(args, "host", None) is not None:
        overrides["host"] = args.host
    if getattr(args, "port", None) is not None:
        overrides["port"] = args.port
    if getattr(args, "workers", None) is not None:
        overrides["workers"] = args.workers
    if args.db is not None:
        if "://" in args.db:
            overrides["database_url"] = args.db
        else:
            overrides["db_path"] = Path(args.db)
    return Settings(**overrides)


def run(args: argparse.Namespace) -> int:
    """Start the server; prints the participant link of every open study."""
    import uvicorn

    from server.app import create_app
    from server.db.migrate import SchemaNotCurrent
    from server.studies.service import describe_study, list_studies

    settings = settings_from(args)
    try:
        app = create_app(settings)
    except SchemaNotCurrent as err:
        print(f"coachable serve: {err}", file=sys.stderr)
        return 2
    from sqlalchemy.engine import make_url

    where = (
        make_url(settings.database_url).render_as_string(hide_password=True)
        if settings.database_url
        else settings.db_path.resolve()
    )
    print(f"Coachable on {settings.base_url} (database: {where}, workers: {settings.workers})")
    for study in app.state.db.call(list_studies):
        if study.is_open:
            described = describe_study(study, settings.base_url)
            print(f"  {study.name}: participant link {described['link']}")
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level="info",
        **settings.websocket_options,
    )
    return 0
