"""``coachable simulate-study``: a thesis user study with simulated participants."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from coachable.plurals import counted
from simulation.backends import BACKENDS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable simulate-study``."""
    parser.add_argument(
        "file",
        type=Path,
        help="the user-study file (TOML), e.g. experiments/user_studies/mountain_car_1.toml",
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="output directory (resumed if it holds runs)"
    )
    parser.add_argument(
        "--participants", type=int, help="simulated participants (default: the thesis's count)"
    )
    parser.add_argument("--runs", type=int, help="runs per condition and participant")
    parser.add_argument("--episodes", type=int, help="training episodes per run")
    parser.add_argument("--eval-episodes", type=int, help="evaluation episodes per trained model")
    parser.add_argument(
        "--seed", type=int, help="the study's seed: other participants, start states and draws"
    )
    parser.add_argument(
        "--backend", choices=BACKENDS, default="local", help="where participants run"
    )
    parser.add_argument("--address", help="Ray cluster address for --backend ray")
    parser.add_argument(
        "--workers", type=int, help="participants simulated in parallel (default: the cores)"
    )
    parser.add_argument("--fresh", action="store_true", help="recompute runs already in --out")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--no-figures", action="store_true", help="write data only")


def _number(value: float | None, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def _interval(entry: dict | None, fmt: str) -> str:
    if entry is None:
        return "-"
    text = format(entry["mean"], fmt)
    if entry["ci95"] is not None:
        low, high = entry["ci95"]
        text += f" [{format(low, fmt)}, {format(high, fmt)}]"
    return text


COLUMNS = {
    "train_return": ("train return", ".1f"),
    "run_return": ("run return", ".0f"),
    "train_success": ("train successes", ".1f"),
    "eval_return": ("eval return", ".1f"),
    "eval_success": ("eval success", ".1%"),
    "interactions": ("interactions/episode", ".1f"),
}
"""Each measure's column title and format, in the order of the table."""
SHOWN = ("train_return", "eval_return", "eval_success", "interactions")
"""The measures always shown; the others when the thesis reports them."""


def report_table(content: dict) -> str:
    """The conditions with the thesis's numbers in brackets, then the tests."""
    reported = {key for c in content["conditions"].values() for key in c["thesis"]}
    keys = [key for key in COLUMNS if key in SHOWN or key in reported]
    header = ("condition", "runs", *(COLUMNS[key][0] for key in keys))
    lines = []
    for label, condition in content["conditions"].items():
        cells = [label, str(condition["runs"])]
        for key in keys:
            fmt = COLUMNS[key][1]
            cell = _interval(condition["measures"].get(key), fmt)
            if key in condition["thesis"]:
                cell += f" ({format(condition['thesis'][key], fmt)})"
            cells.append(cell)
        lines.append(cells)
    widths = [max(len(h), *(len(line[i]) for line in lines)) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    text = [fmt.format(*header), *(fmt.format(*line) for line in lines)]
    for test in content["tests"]:
        thesis = "" if test["thesis_p"] is None else f" (thesis p = {test['thesis_p']:g})"
        text.append(
            f"{test['name']}: {test['a']} {test['mean_a']:.1f} vs {test['b']} "
            f"{test['mean_b']:.1f}, Wilcoxon n = {test['n']}, W = "
            f"{_number(test['statistic'], '.1f')}, p = {test['p']:.3g}{thesis}"
        )
    return "\n".join(text)


def run(args: argparse.Namespace) -> int:
    """Run the study into --out and print its report."""
    from simulation.study_results import run_study
    from simulation.user_study import load_study

    study = load_study(args.file).with_budget(
        args.participants, args.runs, args.episodes, args.eval_episodes, args.seed
    )
    content, computed, reused = run_study(
        study,
        args.out,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.quiet,
        figures=not args.no_figures,
        fresh=args.fresh,
    )
    print(
        f"{study.name} (seed {study.seed}): {counted(study.participants, 'participants')}, "
        f"{counted(computed, 'runs')} computed, {reused} reused from {args.out}",
        file=sys.stderr,
    )
    print("(the thesis's numbers in brackets; 95 % intervals over runs)")
    print(report_table(content))
    print(f"\nwrote {args.out}/study.json, episodes.csv, evaluation.csv, summary.json", end="")
    print("" if args.no_figures else " and figures")
    return 0
