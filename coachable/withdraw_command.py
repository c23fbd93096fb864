"""``coachable withdraw STUDY CODE``: delete a participant who withdrew, with all their data.

The same as the participant page's *Withdraw* in the dashboard, for a lab that works from the
command line. Refused, as in the dashboard, while a live server process on the database holds
the participant's session (its heartbeat says so, ``server.live.presence``).
"""

from __future__ import annotations

import argparse
import time

from coachable.plurals import counted
from coachable.serve_command import add_database_option, settings_from, study_database


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable withdraw``."""
    parser.add_argument("study", help="the study's link name (slug)")
    parser.add_argument("code", help="the participant's anonymous code, from their forms")
    parser.add_argument(
        "--dry-run", action="store_true", help="say what would be deleted, delete nothing"
    )
    add_database_option(parser)


def run(args: argparse.Namespace) -> int:
    """Delete the participant's rows; print how many of each kind went."""
    from server.admin.withdrawal import held_data, participant_by_code, withdraw
    from server.live.presence import sessions_elsewhere

    settings = settings_from(args)
    with study_database(settings) as db:
        try:
            participant_id = db.call(participant_by_code, args.study, args.code)
        except LookupError as err:
            raise ValueError(str(err)) from None
        fresh_since = time.time() - settings.presence_stale_s
        training = db.call(sessions_elsewhere, None, fresh_since, participant_id)
        if training:
            raise ValueError(
                f"the participant is training right now on server process "
                f"{training[0].process.name}; withdraw them once their session has ended"
            )
        if args.dry_run:
            held = db.call(held_data, participant_id)
            print(f"would delete participant {args.code.strip().upper()} and {listing(held)}")
            return 0
        result = db.call(withdraw, participant_id, args.code)
        db.checkpoint()  # a running server keeps the WAL open: truncate it now
    print(
        f"deleted participant {result['code']} of {result['study']} and "
        f"{listing(result['deleted'])}"
    )
    return 0


def listing(counts: dict[str, int]) -> str:
    """``72 steps, 30 interactions, ...``."""
    return ", ".join(counted(n, name) for name, n in counts.items())
