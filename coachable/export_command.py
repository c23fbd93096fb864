"""``coachable export STUDY --out DIR [--minari]``: a study's data as tidy CSV and JSON files,
and with ``--minari`` its trajectories as Minari datasets in ``DIR/minari``."""

from __future__ import annotations

import argparse
from pathlib import Path

from coachable.serve_command import add_database_option, settings_from, study_database

MINARI_FOLDER = "minari"
"""The folder under ``--out`` that holds the Minari datasets (``MINARI_DATASETS_PATH``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable export``."""
    parser.add_argument("study", help="the study's link slug")
    parser.add_argument("--out", type=Path, required=True, help="the folder to write into")
    parser.add_argument(
        "--minari",
        action="store_true",
        help=f"also write one Minari dataset per condition into OUT/{MINARI_FOLDER} "
        "(needs the minari extra: pip install 'coachable[minari]')",
    )
    add_database_option(parser)


def run(args: argparse.Namespace) -> int:
    """Write ``<table>.csv`` and ``<table>.json`` for every table of the study."""
    from server.export.minari import MinariUnavailable, export_minari, minari_format
    from server.export.tables import tables_for_slug, write_export

    settings = settings_from(args)
    if args.minari:
        try:
            minari_format()
        except MinariUnavailable as err:
            raise ValueError(f"minari: {err}") from None
    with study_database(settings) as db:
        tables = db.call(tables_for_slug, args.study)
    if tables is None:
        raise ValueError(f"study: no study called {args.study!r}")
    written = write_export(args.out, tables)
    counts = ", ".join(f"{len(rows)} {name}" for name, rows in tables.items())
    print(f"wrote {len(written)} files to {args.out}: {counts}")
    if args.minari:
        folder = args.out / MINARI_FOLDER
        datasets = export_minari(settings.url, args.study, folder)
        for d in datasets:
            print(f"wrote {d['dataset_id']}: {d['episodes']} episodes, {d['steps']} steps")
        if not datasets:
            print("no Minari dataset: no condition has a finished episode yet")
        print(f"load them with MINARI_DATASETS_PATH={folder.resolve()}")
    return 0
