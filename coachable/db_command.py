"""``coachable db upgrade``: migrate a database to the schema this version of the server needs."""

from __future__ import annotations

import argparse

from coachable.serve_command import add_database_option, settings_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable db``."""
    parser.add_argument(
        "action",
        choices=("upgrade", "current"),
        help="upgrade: migrate to the latest revision; current: show the revision",
    )
    add_database_option(parser)


def run(args: argparse.Namespace) -> int:
    """Upgrade, or print the current and the latest revision."""
    from sqlalchemy import create_engine

    from server.db.migrate import current_revision, head_revision, upgrade

    settings = settings_from(args)
    if args.action == "upgrade":
        upgrade(settings.url)
    engine = create_engine(settings.url)
    try:
        current = current_revision(engine)
    finally:
        engine.dispose()
    print(
        f"database {engine.url.render_as_string(hide_password=True)}: at revision "
        f"{current or 'none'}; latest {head_revision()}"
    )
    return 0
