"""What ``--db`` may name: an existing study database, except for the commands that create one.

A mistyped path would otherwise create and migrate an empty database and then report that the
study does not exist; a path in a folder that does not exist would create the folders too.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

CREATING = {("serve", None), ("db", "upgrade")}
"""(command, action) of the commands that create the SQLite file when it is missing."""


def creates_database(args: argparse.Namespace) -> bool:
    """True for ``serve`` and ``db upgrade``, which create a missing SQLite file."""
    action = getattr(args, "action", None) if args.command == "db" else None
    return (args.command, action) in CREATING


def database_problem(path: Path, creating: bool) -> str | None:
    """Why the SQLite file ``path`` cannot be used, or None."""
    path = path.expanduser()
    if not path.parent.is_dir():
        return (
            f"no folder {path.parent} for the database {path}; "
            f"create it first (mkdir -p {shlex.quote(str(path.parent))})"
        )
    if path.is_dir():
        return f"the database {path} is a folder; name a file, e.g. {path / 'coachable.db'}"
    if not creating and not path.exists():
        return (
            f"no database at {path}; `coachable db upgrade --db {shlex.quote(str(path))}` "
            "creates one"
        )
    return None


def check_database(args: argparse.Namespace) -> None:
    """Raise ValueError when the command's ``--db`` (or the configured SQLite file) is not
    there and the command would not create it; a database URL is not checked."""
    if not hasattr(args, "db"):
        return
    from coachable.serve_command import settings_from

    settings = settings_from(args)
    if not settings.embedded:
        return
    problem = database_problem(settings.db_path, creates_database(args))
    if problem is not None:
        raise ValueError(problem)
