"""``coachable export STUDY --out DIR [--minari]``: a study's data as tidy CSV and JSON files,
and with ``--minari`` its trajectories as Minari datasets in ``DIR/minari``."""

from __future__ import annotations

import argparse
from pathlib import Path

from coachable.failures import install_command, install_hint
from coachable.plurals import counted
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
        f"(needs the minari extra; {install_hint('minari')})",
    )
    add_database_option(parser)


def run(args: argparse.Namespace) -> int:
    """Write ``<table>.csv`` and ``<table>.json`` for every table of the study."""
    from server.export.minari import INSTALL, MinariUnavailable, export_minari, minari_format
    from server.export.tables import tables_for_slug, write_export

    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"--out: {args.out} is a file; name the folder to write into")
    settings = settings_from(args)
    if args.minari:
        try:
            minari_format()
        except MinariUnavailable as err:
            # The server's message names a plain pip; here the checkout's virtualenv is meant.
            message = str(err).replace(INSTALL, install_command("minari"))
            raise ValueError(f"minari: {message}") from None
    with study_database(settings) as db:
        tables = db.call(tables_for_slug, args.study)
    if tables is None:
        raise ValueError(f"study: no study called {args.study!r}")
    written = write_export(args.out, tables)
    counts = ", ".join(counted(len(rows), name) for name, rows in tables.items())
    print(f"wrote {counted(len(written), 'files')} to {args.out}: {counts}")
    if args.minari:
        folder = args.out / MINARI_FOLDER
        datasets = export_minari(settings.url, args.study, folder)
        for d in datasets:
            print(
                f"wrote {d['dataset_id']}: {counted(d['episodes'], 'episodes')}, "
                f"{counted(d['steps'], 'steps')}"
            )
        if not datasets:
            print("no Minari dataset: no condition has a finished episode yet")
        print(f"load them with MINARI_DATASETS_PATH={folder.resolve()}")
    return 0
