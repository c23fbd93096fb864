"""The ``coachable`` command: one entry point, a subcommand per job, ``--help`` on each.

Only the chosen subcommand's module is imported, and each imports torch, the server or
matplotlib inside its ``run``: ``coachable --help`` starts in a fraction of a second.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from collections.abc import Sequence
from types import ModuleType

Command = tuple[str, str, str]
"""A subcommand: its name, its one-line help and the module with its arguments and ``run``."""

COMMANDS: list[Command] = [
    ("envs", "list the environments with their study metadata", "coachable.envs_command"),
    (
        "demo",
        "run a teacher-driven training and write the last episode as an animation",
        "coachable.demo",
    ),
    (
        "simulate",
        "run an experiment file with a simulated teacher; write data and figures",
        "coachable.simulate_command",
    ),
    (
        "simulate-study",
        "run a thesis user study with simulated participants; write data, figures, tests",
        "coachable.user_study_command",
    ),
    (
        "sweep",
        "grid search over hyperparameters; report the best setting per algorithm",
        "coachable.sweep_command",
    ),
    (
        "results",
        "run the experiment files over several seeds; regenerate docs/results.md's tables",
        "coachable.results_command",
    ),
    (
        "serve",
        "run the study server (participant pages and live training sessions)",
        "coachable.serve_command",
    ),
    ("db", "migrate the study database (coachable db upgrade)", "coachable.db_command"),
    (
        "admin",
        "create a dashboard account (coachable admin create NAME)",
        "coachable.admin_command",
    ),
    (
        "export",
        "write a study's data as tidy CSV and JSON, or Minari datasets "
        "(coachable export STUDY --out DIR [--minari])",
        "coachable.export_command",
    ),
    (
        "evaluate",
        "play the pending evaluations of the learned models (coachable evaluate --study SLUG)",
        "coachable.evaluate_command",
    ),
    (
        "withdraw",
        "delete a participant who withdrew, with all their data (coachable withdraw STUDY CODE)",
        "coachable.withdraw_command",
    ),
    (
        "pilot",
        "take a study end to end with simulated participants, or delete them "
        "(coachable pilot STUDY --participants N [--delete])",
        "coachable.pilot_command",
    ),
]


def command_module(name: str) -> ModuleType:
    """The module of the subcommand ``name`` (imported now)."""
    module = next(m for n, _, m in COMMANDS if n == name)
    return importlib.import_module(module)


def chosen_command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names, if any (the top level has no options but ``--help``)."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in {n for n, _, _ in COMMANDS} else None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser; the options of the subcommand ``argv`` names (of every one if
    ``argv`` is None) are added, which imports its module."""
    parser = argparse.ArgumentParser(
        prog="coachable",
        description="Coachable: user studies of interactive reinforcement learning.",
    )
    chosen = None if argv is None else chosen_command(argv)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, help_text, _ in COMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        if argv is None or name == chosen:
            module = command_module(name)
            module.add_arguments(p)
            p.set_defaults(run=module.run)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: the command stops as it does on Ctrl-C."""


def _terminated(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen subcommand; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    # A job scheduler's SIGTERM (or `kill`) stops a long command as Ctrl-C does: cleanly, with
    # its worker processes (``serve`` installs handlers of its own).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminated) if main_thread else None
    try:
        from coachable.database_option import check_database

        check_database(args)
        return int(args.run(args) or 0)
    except KeyboardInterrupt as stop:
        how = "terminated" if isinstance(stop, Terminated) else "interrupted"
        print(f"coachable {args.command}: {how}", file=sys.stderr)
        return 128 + (signal.SIGTERM if isinstance(stop, Terminated) else signal.SIGINT)
    except Exception as err:
        from coachable.failures import explain

        message = explain(err, args)
        if message is None:
            raise
        print(f"coachable {args.command}: error: {message}", file=sys.stderr)
        return 2
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
