"""One line for each failure a command meets in normal use, instead of a traceback."""

from __future__ import annotations

import argparse
import sys

INSTALL = ".venv/bin/pip install -e '.[{extra}]'"
"""How an extra is installed from the checkout, into the virtualenv ``make serve`` made."""

DRIVERS = {"psycopg": "postgres", "psycopg2": "postgres"}
"""Modules a database URL may need, and the extra that installs them."""


def install_command(extra: str) -> str:
    """``.venv/bin/pip install -e '.[ray]'`` for ``extra``."""
    return INSTALL.format(extra=extra)


def install_hint(extra: str) -> str:
    """How to install ``extra``, said the same everywhere."""
    return f"install the {extra} extra from the checkout: {install_command(extra)}"


def database_url(args: argparse.Namespace) -> str:
    """The database the command opened, as a URL without its password."""
    try:
        from sqlalchemy.engine import make_url

        from coachable.serve_command import settings_from

        return make_url(settings_from(args).url).render_as_string(hide_password=True)
    except Exception:  # the settings themselves are what failed
        return "the database"


def explain(err: Exception, args: argparse.Namespace) -> str | None:
    """The message for ``err`` raised by a command, or None if it is a bug (a traceback)."""
    if isinstance(err, ValueError | FileNotFoundError):
        return str(err)
    if isinstance(err, ModuleNotFoundError) and err.name in DRIVERS:
        return (
            f"{database_url(args)} needs the {err.name} driver; {install_hint(DRIVERS[err.name])}"
        )
    exc = sys.modules.get("sqlalchemy.exc")
    if exc is not None and isinstance(err, exc.OperationalError | exc.InterfaceError):
        reason = str(getattr(err, "orig", err)).strip().splitlines()
        return f"cannot use {database_url(args)}: {reason[0] if reason else type(err).__name__}"
    migrate = sys.modules.get("server.db.migrate")
    if migrate is not None and isinstance(err, migrate.SchemaNotCurrent):
        return f"{database_url(args)}: {err}"
    if isinstance(err, OSError) and err.strerror:
        where = f": {err.filename}" if err.filename else ""
        return f"{err.strerror}{where}"
    return None
