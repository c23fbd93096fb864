"""``coachable results``: run the experiment files over several seeds, regenerate docs/results.md.

Each experiment runs once per experiment seed into ``--out/<experiment>/seed-<s>/`` (resumed
from what is there, as ``coachable simulate`` does); then its claims are computed over the
seeds and written into docs/results.md's block for it, with the data behind them in
``docs/results/<experiment>.json`` and the first seed's figures in ``docs/figures/``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from coachable.plurals import counted

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
DOCS = Path(__file__).resolve().parents[1] / "docs"


def reproducible() -> list[str]:
    """The experiment files ``coachable results`` runs by default: those with claims."""
    from simulation.reproductions import REPRODUCTIONS

    return [name for name in REPRODUCTIONS if (EXPERIMENTS / f"{name}.toml").is_file()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable results``."""
    parser.add_argument(
        "experiments",
        nargs="*",
        metavar="EXPERIMENT",
        help="experiment files by name, e.g. gridworld taxi (default: every file with claims: "
        "gridworld, taxi, mountain_car, mountain_car_reward, mountain_car_sarsa)",
    )
    parser.add_argument(
        "--seeds", type=int, default=3, help="experiment seeds per file (default: 3)"
    )
    parser.add_argument(
        "--first-seed",
        type=int,
        help="the first experiment seed; the others follow it (default: the file's seed)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        help="where the runs are kept, one directory per experiment and seed (default: results)",
    )
    parser.add_argument(
        "--docs",
        type=Path,
        default=DOCS,
        help="the docs directory to write into (default: this checkout's docs)",
    )
    parser.add_argument(
        "--runs",
        type=int,
        help="training runs per algorithm, for a quick look (default: the file's)",
    )
    parser.add_argument(
        "--episodes", type=int, help="training episodes per run (default: the file's)"
    )
    parser.add_argument("--eval-episodes", type=int, help="evaluation episodes per trained model")
    parser.add_argument(
        "--workers", type=int, help="parallel jobs (default: the cores of this machine)"
    )
    parser.add_argument("--fresh", action="store_true", help="recompute runs already in --out")
    parser.add_argument(
        "--no-figures",
        action="store_true",
        help="tables and data only; the figures in docs/figures stay as they are",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    """Run each experiment over the seeds and write its table, data and figures."""
    from simulation.experiment import load_experiment
    from simulation.report import write_report
    from simulation.reproductions import REPRODUCTIONS
    from simulation.seeds import run_over_seeds, seeds_of

    if args.seeds < 1:
        raise ValueError(f"--seeds: expected at least 1, got {args.seeds}")
    names = args.experiments or reproducible()
    unknown = [n for n in names if n not in REPRODUCTIONS]
    if unknown:
        raise ValueError(
            f"EXPERIMENT: no claims are defined for {', '.join(unknown)}; "
            f"expected some of {', '.join(REPRODUCTIONS)}"
        )
    for name in names:
        experiment = load_experiment(EXPERIMENTS / f"{name}.toml").with_budget(
            args.runs, args.episodes, args.eval_episodes
        )
        seeds = seeds_of(experiment, args.seeds, args.first_seed)
        print(f"{name}: seeds {', '.join(map(str, seeds))}", file=sys.stderr)
        out = args.out / name
        results = run_over_seeds(
            experiment,
            seeds,
            out,
            figures_seed=None if args.no_figures else seeds[0],
            workers=args.workers,
            progress=not args.quiet,
            fresh=args.fresh,
        )
        reproduction = REPRODUCTIONS[name]
        evidence = reproduction.evidence(results)
        written = write_report(
            experiment,
            reproduction,
            evidence,
            seeds,
            out,
            args.docs,
            figures=not args.no_figures,
            budget={
                "runs": args.runs,
                "episodes": args.episodes,
                "eval_episodes": args.eval_episodes,
            },
        )
        block = any(p.name == "results.md" for p in written)
        print(
            f"{name}: {counted(len(seeds), 'seeds')}; wrote "
            + ", ".join(str(p) for p in written)
            + ("" if block else f" (docs/results.md has no block for {name})")
        )
    return 0
