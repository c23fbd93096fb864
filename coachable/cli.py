"""The ``coachable`` command: one entry point, a subcommand per job, ``--help`` on each."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable, Sequence

from coachable import (
    admin_command,
    db_command,
    demo,
    envs_command,
    evaluate_command,
    export_command,
    serve_command,
    simulate_command,
    sweep_command,
    withdraw_command,
)

Command = tuple[str, str, Callable[[argparse.ArgumentParser], None], Callable[..., int]]

COMMANDS: list[Command] = [
    (
        "envs",
        "list the environments with their study metadata",
        envs_command.add_arguments,
        envs_command.run,
    ),
    (
        "demo",
        "run a teacher-driven training and write the last episode as an animation",
        demo.add_arguments,
        demo.run,
    ),
    (
        "simulate",
        "run an experiment file with a simulated teacher; write data and figures",
        simulate_command.add_arguments,
        simulate_command.run,
    ),
    (
        "sweep",
        "grid search over hyperparameters; report the best setting per algorithm",
        sweep_command.add_arguments,
        sweep_command.run,
    ),
    (
        "serve",
        "run the study server (participant pages and live training sessions)",
        serve_command.add_arguments,
        serve_command.run,
    ),
    (
        "db",
        "migrate the study database (coachable db upgrade)",
        db_command.add_arguments,
        db_command.run,
    ),
    (
        "admin",
        "create a dashboard account (coachable admin create NAME)",
        admin_command.add_arguments,
        admin_command.run,
    ),
    (
        "export",
        "write a study's data as tidy CSV and JSON, or Minari datasets "
        "(coachable export STUDY --out DIR [--minari])",
        export_command.add_arguments,
        export_command.run,
    ),
    (
        "evaluate",
        "play the pending evaluations of the learned models (coachable evaluate --study SLUG)",
        evaluate_command.add_arguments,
        evaluate_command.run,
    ),
    (
        "withdraw",
        "delete a participant who withdrew, with all their data (coachable withdraw STUDY CODE)",
        withdraw_command.add_arguments,
        withdraw_command.run,
    ),
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="coachable",
        description="Coachable: user studies of interactive reinforcement learning.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, help_text, add_arguments, run in COMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        add_arguments(p)
        p.set_defaults(run=run)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: the command stops as it does on Ctrl-C."""


def _terminated(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    # A job scheduler's SIGTERM (or `kill`) stops a long command as Ctrl-C does: cleanly, with
    # its worker processes (``serve`` installs handlers of its own).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminated) if main_thread else None
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"coachable {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as stop:
        how = "terminated" if isinstance(stop, Terminated) else "interrupted"
        print(f"coachable {args.command}: {how}", file=sys.stderr)
        return 128 + (signal.SIGTERM if isinstance(stop, Terminated) else signal.SIGINT)
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
