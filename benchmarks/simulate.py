"""Wall time of the full gridworld reproduction (4 algorithms x 20 runs), local pool against Ray.

    python benchmarks/simulate.py [--experiment experiments/gridworld.toml] [--workers 2]

Runs the experiment from scratch on each backend into a temporary directory, prints the wall
times side by side and checks that both backends produced the same numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The repo root instead of this folder: benchmarks/agents.py would shadow the agents package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent]
sys.path.insert(0, str(ROOT))

from simulation.backends import default_workers  # noqa: E402
from simulation.experiment import load_experiment  # noqa: E402
from simulation.simulate import run_experiment  # noqa: E402


def without_times(summary: dict) -> dict:
    """The summary without its wall times, which differ from run to run."""
    return {
        label: {k: v for k, v in s.items() if k != "wall_time_s"}
        for label, s in summary["algorithms"].items()
    }


def main() -> None:
    """Run the experiment on both backends and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", type=Path, default=ROOT / "experiments" / "gridworld.toml")
    parser.add_argument("--workers", type=int, default=default_workers())
    parser.add_argument("--runs", type=int, help="runs per algorithm (default: the file's)")
    args = parser.parse_args()
    experiment = load_experiment(args.experiment).with_budget(runs=args.runs)
    jobs = sum(experiment.runs_of(s) for s in experiment.algorithms)
    rows = []
    summaries = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("local", "ray"):
            start = time.perf_counter()
            outcome = run_experiment(
                experiment,
                Path(tmp) / backend,
                backend=backend,
                workers=args.workers,
                progress=False,
                fresh=True,
            )
            wall = time.perf_counter() - start
            compute = sum(r.wall_time_s for r in outcome.results)
            summaries[backend] = without_times(outcome.summary)
            rows.append((backend, args.workers, jobs, wall, compute))
    same = summaries["local"] == summaries["ray"]
    print(f"{experiment.name}: {len(experiment.algorithms)} algorithms, {jobs} runs")
    print(f"{'backend':<8} {'workers':>7} {'runs':>5} {'wall s':>8} {'job time s':>10}")
    for backend, workers, n, wall, compute in rows:
        print(f"{backend:<8} {workers:>7} {n:>5} {wall:>8.1f} {compute:>10.1f}")
    print(f"identical results: {'yes' if same else 'NO'}")
    if not same:
        print(json.dumps(summaries, indent=1)[:2000])


if __name__ == "__main__":
    main()
