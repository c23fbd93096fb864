"""``coachable simulate``: run an experiment file with a simulated teacher; data and figures."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from coachable.plurals import counted
from simulation.backends import BACKENDS
from simulation.experiment import Experiment, load_experiment


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """The options ``simulate`` and ``sweep`` share: budget, backend, resume."""
    parser.add_argument(
        "file", type=Path, help="the experiment file (TOML), e.g. experiments/gridworld.toml"
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="output directory (resumed if it holds runs)"
    )
    parser.add_argument(
        "--runs", type=int, help="training runs per algorithm (default: the file's)"
    )
    parser.add_argument(
        "--episodes", type=int, help="training episodes per run (default: the file's)"
    )
    parser.add_argument("--eval-episodes", type=int, help="evaluation episodes per trained model")
    parser.add_argument(
        "--algorithms",
        nargs="+",
        metavar="LABEL",
        help="run only these algorithms of the file (by label)",
    )
    parser.add_argument(
        "--backend", choices=BACKENDS, default="local", help="where jobs run (default: local)"
    )
    parser.add_argument(
        "--address", help="Ray cluster address for --backend ray (default: start a local Ray)"
    )
    parser.add_argument(
        "--workers", type=int, help="parallel jobs (default: the cores of this machine)"
    )
    parser.add_argument("--fresh", action="store_true", help="recompute runs already in --out")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable simulate``."""
    add_backend_arguments(parser)
    parser.add_argument(
        "--no-figures",
        action="store_true",
        help="write data only (a previous run's figures in --out are deleted)",
    )


def experiment_from_args(args: argparse.Namespace) -> Experiment:
    """The experiment file with the command line's budget and algorithm choice applied."""
    experiment = load_experiment(args.file)
    if args.algorithms:
        labels = [s.label for s in experiment.algorithms]
        unknown = [a for a in args.algorithms if a not in labels]
        if unknown:
            raise ValueError(
                f"no algorithm labelled {', '.join(unknown)}; labels: {', '.join(labels)}"
            )
        kept = tuple(s for s in experiment.algorithms if s.label in args.algorithms)
        experiment = dataclasses.replace(experiment, algorithms=kept)
    return experiment.with_budget(args.runs, args.episodes, args.eval_episodes)


def backend_options(args: argparse.Namespace) -> dict:
    """The keyword arguments of ``run_experiment`` the command line sets."""
    return {
        "backend": args.backend,
        "workers": args.workers,
        "address": args.address,
        "progress": not args.quiet,
        "fresh": args.fresh,
    }


def _number(value: float | None, fmt: str = ".1f") -> str:
    return "-" if value is None else format(value, fmt)


def summary_table(summary: dict) -> str:
    """The summary as a terminal table: last training return, evaluation, time."""
    header = (
        "algorithm",
        "train (last)",
        "eval mean",
        "eval median",
        "success",
        "no goal",
        "time s",
    )
    lines = []
    for label, s in summary["algorithms"].items():
        curve = s["train_return_mean"]
        lines.append(
            (
                label,
                _number(curve[-1] if curve else None),
                _number(s["eval_return_mean"]),
                _number(s["eval_return_median"]),
                _number(s["eval_success_rate"], ".0%")
                if s["eval_success_rate"] is not None
                else "-",
                _number(s["eval_no_goal_rate"], ".1%")
                if s["eval_no_goal_rate"] is not None
                else "-",
                _number(s["wall_time_s"]),
            )
        )
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*header), *(fmt.format(*line) for line in lines)])


def run(args: argparse.Namespace) -> int:
    """Run the experiment into --out and print its summary."""
    from simulation.simulate import run_experiment

    experiment = experiment_from_args(args)
    outcome = run_experiment(
        experiment, args.out, figures=not args.no_figures, **backend_options(args)
    )
    print(
        f"{experiment.name}: {counted(outcome.computed, 'runs')} computed, {outcome.reused} reused "
        f"from {args.out}",
        file=sys.stderr,
    )
    print(summary_table(outcome.summary))
    print(
        f"\nwrote {args.out}/episodes.csv, evaluation.csv, summary.json"
        + ("" if args.no_figures else " and figures")
    )
    if outcome.removed_figures:
        names = ", ".join(p.name for p in outcome.removed_figures)
        print(f"deleted the previous run's figures, which showed other numbers: {names}")
    return 0
