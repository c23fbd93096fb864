"""``coachable pilot STUDY --participants N``: a study taken end to end by simulated participants.

Each simulated participant goes through the study's real flow over HTTP and the live WebSocket
(consent, forms answered with plausible values, familiarization, every run, the
questionnaires), taught by a simulated teacher: the thesis's oracle or the human-like teacher.
Against a running server (``--url``, on the same database), or against one the command starts
on loopback itself. Pilot participants are marked as such: left out of the results unless the
researcher shows them, exported with a ``pilot`` column, and deleted at once with ``--delete``.
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from coachable.plurals import counted
from coachable.serve_command import add_database_option, settings_from, study_database


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable pilot``."""
    parser.add_argument("study", help="the study's link name (slug)")
    parser.add_argument(
        "--participants", type=int, default=3, help="simulated participants (default: 3)"
    )
    parser.add_argument(
        "--teacher",
        choices=("oracle", "human-like"),
        default="oracle",
        help="who teaches: the thesis's oracle or the human-like teacher model (default: oracle)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="train this many times faster than the study's pace (the study's pilot speed, "
        "for pilot participants only; default: 1)",
    )
    parser.add_argument(
        "--url",
        default=None,
        help="a running server on the same database, e.g. http://127.0.0.1:8000 "
        "(default: start one on loopback for the pilot)",
    )
    parser.add_argument(
        "--at-once", type=int, default=8, help="participants training at the same time (default: 8)"
    )
    parser.add_argument("--seed", type=int, default=0, help="the teachers' and answers' seed")
    parser.add_argument(
        "--delete",
        action="store_true",
        help="delete the study's pilot participants with all their data instead",
    )
    add_database_option(parser)


def run(args: argparse.Namespace) -> int:
    """Run the pilot (or delete the pilots); print what happened."""
    from server.pilot.service import check_pilotable, pilot_study, set_pilot_speed

    settings = settings_from(args)
    with study_database(settings) as db:
        try:
            db.call(pilot_study, args.study)
        except LookupError as err:
            raise ValueError(str(err)) from None
        if args.delete:
            return delete(db, settings, args.study)
        if args.participants < 1:
            raise ValueError(f"--participants: need at least one, got {args.participants}")
        db.call(check_pilotable, args.study)  # every condition has a simulated teacher
        db.call(set_pilot_speed, args.study, args.speed)
        if args.url is not None:
            progress = pilot(db, args.url.rstrip("/"), args)
        else:
            overrides = {"joins_per_address": args.participants + 5}
            with loopback_server(settings, **overrides) as url:
                progress = pilot(db, url, args)
                wait_for_evaluations(db, args.study)
    print(
        f"{counted(progress.finished, 'pilot participants')} of {args.study} finished"
        + (f", {progress.failed} failed" if progress.failed else "")
        + f": {', '.join(progress.codes)}"
    )
    for error in progress.errors:
        print(f"  {error}")
    print(f"results with the pilots: /admin/studies/{args.study}/results?pilots=1")
    return 0 if progress.failed == 0 else 1


def pilot(db: Any, url: str, args: argparse.Namespace) -> Any:
    """The pilot's participants against the server at ``url``, reporting as they finish."""
    from server.pilot.runner import PilotProgress, PilotTarget, run_pilot

    progress = PilotProgress(args.study, args.participants, args.teacher, args.speed)
    who = counted(args.participants, "simulated participants")
    print(
        f"piloting {args.study} at {url} with {who} ({args.teacher} teacher, speed {args.speed:g})"
    )
    asyncio.run(run_pilot(PilotTarget(url, db.run), progress, args.seed, args.at_once))
    return progress


def delete(db: Any, settings: Any, slug: str) -> int:
    """Delete the study's pilots, unless one of them is training on a live server now."""
    from server.live.presence import sessions_elsewhere
    from server.pilot.service import delete_pilots, pilot_ids

    fresh_since = time.time() - settings.presence_stale_s
    for participant_id in db.call(pilot_ids, slug):
        if db.call(sessions_elsewhere, None, fresh_since, participant_id):
            raise ValueError("a pilot participant is training right now; delete them afterwards")
    result = db.call(delete_pilots, slug)
    db.checkpoint()
    rows = ", ".join(counted(n, name) for name, n in result["deleted"].items())
    print(
        f"deleted {counted(result['participants'], 'pilot participants')} of {slug}"
        + (f" and {rows}" if rows else "")
    )
    return 0


@contextmanager
def loopback_server(settings: Any, **overrides: Any) -> Iterator[str]:
    """The study server on a free loopback port, in a thread, for the pilot; its address."""
    import uvicorn

    from server.app import create_app
    from server.limits import connection_options

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    fields = {"host": "127.0.0.1", "port": port, "seed_demo": False, **overrides}
    settings = settings.model_copy(update=fields)
    app = create_app(settings)
    config = uvicorn.Config(
        app, log_level="warning", **settings.websocket_options, **connection_options(settings)
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    while not server.started:
        if not thread.is_alive():
            raise RuntimeError("the pilot's server did not start")
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(60)


def wait_for_evaluations(db: Any, slug: str, timeout: float = 600.0) -> None:
    """Wait while the server evaluates the pilots' learned models (the results show them)."""
    from server.evaluation.queue import study_progress
    from server.pilot.service import pilot_study

    study_id = db.call(lambda session: pilot_study(session, slug).id)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        progress = db.call(study_progress, study_id)
        if progress["finished"]:
            return
        time.sleep(0.5)
    print("the evaluations are still running; the server that runs next finishes them")
