"""``coachable export STUDY --out DIR``: a study's data as tidy CSV and JSON files."""

from __future__ import annotations

import argparse
from pathlib import Path

from coachable.serve_command import settings_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable export``."""
    parser.add_argument("study", help="the study's link slug")
    parser.add_argument("--out", type=Path, required=True, help="the folder to write into")
    parser.add_argument(
        "--db",
        default=None,
        help="the SQLite file (default: ./coachable.db) or a database URL (also: DATABASE_URL)",
    )


def run(args: argparse.Namespace) -> int:
    """Write ``<table>.csv`` and ``<table>.json`` for every table of the study."""
    from server.db.engine import Database
    from server.db.migrate import prepare
    from server.export.tables import tables_for_slug, write_export

    args.host = args.port = None
    settings = settings_from(args)
    prepare(settings.url, settings.embedded)
    db = Database(settings.url)
    try:
        tables = db.call(tables_for_slug, args.study)
    finally:
        db.close()
    if tables is None:
        raise ValueError(f"study: no study called {args.study!r}")
    written = write_export(args.out, tables)
    counts = ", ".join(f"{len(rows)} {name}" for name, rows in tables.items())
    print(f"wrote {len(written)} files to {args.out}: {counts}")
    return 0
