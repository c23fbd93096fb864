"""``coachable sweep``: grid search over hyperparameters; the best setting per algorithm."""

from __future__ import annotations

import argparse
import sys

from coachable.plurals import counted
from coachable.simulate_command import add_backend_arguments, backend_options, experiment_from_args
from simulation.experiment import SCORES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable sweep``."""
    add_backend_arguments(parser)
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="values of one setting, e.g. q.alpha=0.01,0.1 or Advice:a.alpha=0.01,0.1 or "
        "teacher.human.error=0,0.1 (repeat for more keys; added to the file's [sweep] grid)",
    )
    parser.add_argument(
        "--score",
        choices=SCORES,
        help="what the best setting maximises: eval (mean evaluation return) or train (mean "
        "training return); default: the file's, else eval",
    )


def run(args: argparse.Namespace) -> int:
    """Run every setting, print the table of all and of the best, write sweep.csv and best.csv."""
    from simulation.sweep import format_table, parse_grid, run_sweep

    experiment = experiment_from_args(args)
    outcome = run_sweep(
        experiment, parse_grid(args.grid), args.out, score=args.score, **backend_options(args)
    )
    print(
        f"{experiment.name}: {counted(outcome.computed, 'runs')} computed, {outcome.reused} reused "
        f"from {args.out}",
        file=sys.stderr,
    )
    print("every setting:")
    print(format_table(outcome.rows, outcome.keys, outcome.score))
    print("\nbest setting per algorithm:")
    print(format_table(outcome.best, outcome.keys, outcome.score))
    print(f"\nwrote {args.out}/sweep.csv, best.csv, sweep.png/svg and best/ figures")
    return 0
