"""``coachable serve``: the study server, with its database migrated and the demo study seeded."""

from __future__ import annotations

import argparse
import contextlib
import copy
import logging
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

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


APP_LOGGERS = ("server", "coachable", "envs", "agents")
"""The application's own loggers (``logging.getLogger(__name__)`` in these packages)."""
LOG_FORMAT = "%(asctime)s %(levelprefix)s %(name)s: %(message)s"


class RedactCodes(logging.Filter):
    """Replaces the value of any ``code`` query parameter in uvicorn's access log lines.

    The API takes a withdrawal's code in the body, and refuses it in the URL; the refused
    request's URL would still be logged with the code, which links the log to the forms.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) > 2 and isinstance(args[2], str):
            redacted = CODE_PARAMETER.sub(r"\1code=[redacted]", args[2])
            if redacted != args[2]:
                record.args = (*args[:2], redacted, *args[3:])
        return True


CODE_PARAMETER = re.compile(r"([?&])code=[^&#\s]*")


def logging_config() -> dict[str, Any]:
    """uvicorn's logging, with the application's loggers at INFO to stderr beside it (the
    withdrawals, the closed abusive sockets, the database's retries) and the access log's
    ``code`` parameters redacted."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config["formatters"]["app"] = {
        "()": "uvicorn.logging.DefaultFormatter",
        "fmt": LOG_FORMAT,
        "use_colors": None,
    }
    config["handlers"]["app"] = {
        "formatter": "app",
        "class": "logging.StreamHandler",
        "stream": "ext://sys.stderr",
    }
    for name in APP_LOGGERS:
        config["loggers"][name] = {"handlers": ["app"], "level": "INFO", "propagate": False}
    config.setdefault("filters", {})["redact_codes"] = {"()": RedactCodes}
    config["handlers"]["access"]["filters"] = ["redact_codes"]
    return config


def run(args: argparse.Namespace) -> int:
    """Start the server; prints the participant link of every open study."""
    import uvicorn

    from server.app import create_app
    from server.db.migrate import SchemaNotCurrent
    from server.limits import connection_options, raise_descriptor_limit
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
    print(
        f"  dashboard: {settings.base_url}/admin (an account: coachable admin create NAME"
        f"{'' if settings.database_url else f' --db {settings.db_path}'})"
    )
    descriptors = raise_descriptor_limit()
    limits = connection_options(settings, descriptors)
    print(
        f"  limits: {limits['limit_concurrency']} connections ({descriptors} descriptors), "
        f"headers {settings.max_header_bytes} B in {settings.header_timeout_s:g} s, "
        f"bodies {settings.max_body_bytes} B in {settings.body_timeout_s:g} s"
    )
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level="info",
        log_config=logging_config(),
        **settings.websocket_options,
        **limits,
    )
    return 0
