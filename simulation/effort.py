"""Return by human effort: the comparison of kinds of input at equal effort.

Every episode row counts ``inputs`` (presses and preference answers) and ``teacher_seconds``
(``simulation.preference_queries``). ``effort_figure`` draws, per algorithm, the mean return
against the cumulative inputs and against the cumulative teacher seconds (each run's curve
interpolated onto a common axis, then averaged over runs); ``effort_table`` gives the numbers
behind it as Markdown. ``python -m simulation.effort FILE --out DIR --figure PNG`` runs (or
resumes) the experiment and writes both.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from simulation.experiment import Experiment, load_experiment
from simulation.results import by_algorithm
from simulation.runner import RunResult


def smoothed(returns: np.ndarray, window: int) -> np.ndarray:
    """The running mean over the last ``window`` episodes (the first ones over fewer)."""
    kernel = np.ones(window) / window
    return np.convolve(np.pad(returns, (window - 1, 0), mode="edge"), kernel, "valid")


def effort_curve(
    results: Sequence[RunResult], column: str, grid: np.ndarray, window: int
) -> np.ndarray:
    """Mean over runs of the (smoothed) return against cumulative ``column``, on ``grid``.

    Beyond a run's total effort its curve is undefined (NaN), and so is the mean: the curve
    ends where the run that spent least ends, rather than average fewer runs further on.
    """
    curves = []
    for r in results:
        spent = np.cumsum([row[column] for row in r.episodes], dtype=np.float64)
        returns = np.array([row["return"] for row in r.episodes], dtype=np.float64)
        smooth = smoothed(returns, window)
        curve = np.interp(grid, spent, smooth, left=smooth[0], right=np.nan)
        curves.append(curve)
    if not curves:
        return np.full(grid.shape, np.nan)
    return np.mean(np.array(curves), axis=0)


def effort_figure(
    experiment: Experiment, results: Sequence[RunResult], path: Path, window: int = 5
) -> Path:
    """Return by episode, by inputs and by teacher seconds, one panel each, written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from simulation.plots import line_style

    grouped = by_algorithm(experiment, results)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for column, ax, xlabel in (
        (None, axes[0], "training episode"),
        ("inputs", axes[1], "human inputs (presses and answers), cumulative"),
        ("teacher_seconds", axes[2], "teacher seconds, cumulative"),
    ):
        if column is None:
            for i, (label, rs) in enumerate(grouped.items()):
                n = len(rs[0].episodes)
                grid = np.arange(n, dtype=np.float64)
                returns = np.array([[row["return"] for row in r.episodes] for r in rs])
                mean = np.mean([smoothed(x, window) for x in returns], axis=0)
                ax.plot(
                    grid + 1,
                    mean,
                    label=f"{label} ({len(rs)} runs)",
                    markersize=4,
                    markevery=max(1, n // 10),
                    **line_style(i),
                )
        else:
            top = max(sum(row[column] for row in r.episodes) for rs in grouped.values() for r in rs)
            grid = np.linspace(0, max(top, 1.0), 200)
            for i, (label, rs) in enumerate(grouped.items()):
                if all(sum(row[column] for row in r.episodes) == 0 for r in rs):
                    continue  # no human input: nothing to draw against effort
                curve = effort_curve(rs, column, grid, window)
                style = dict(markersize=4, markevery=20, **line_style(i))
                ax.plot(grid, curve, label=label, **style)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"episodic return (mean of the last {window} episodes)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(experiment.title or experiment.name)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150, metadata={})
    plt.close(fig)
    return path


def effort_table(experiment: Experiment, results: Sequence[RunResult], last: int = 10) -> str:
    """A Markdown table: effort per episode, the return of the last episodes, evaluation."""
    lines = [
        "| algorithm | runs | inputs / episode | teacher s / episode | answers / run "
        f"| return, last {last} episodes | evaluation return |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, rs in by_algorithm(experiment, results).items():
        rows = [row for r in rs for row in r.episodes]
        per_run_last = [np.mean([row["return"] for row in r.episodes[-last:]]) for r in rs]
        evals = [row["return"] for r in rs for row in r.evaluation]
        answers = np.mean([sum(row["answers"] for row in r.episodes) for r in rs])
        lines.append(
            f"| {label} | {len(rs)} | {np.mean([r['inputs'] for r in rows]):.1f} "
            f"| {np.mean([r['teacher_seconds'] for r in rows]):.1f} | {answers:.0f} "
            f"| {np.mean(per_run_last):.1f} ± {np.std(per_run_last):.1f} "
            f"| {np.mean(evals) if evals else float('nan'):.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Run (or resume) an experiment, then write its effort figure and table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", help="the experiment file")
    parser.add_argument("--out", required=True, help="results directory (resumed)")
    parser.add_argument("--figure", required=True, help="where to write the PNG")
    parser.add_argument("--runs", type=int)
    parser.add_argument("--episodes", type=int)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    from simulation.simulate import run_experiment

    experiment = load_experiment(args.file).with_budget(runs=args.runs, episodes=args.episodes)
    outcome = run_experiment(experiment, args.out, workers=args.workers, progress=False)
    effort_figure(experiment, outcome.results, Path(args.figure))
    table = effort_table(experiment, outcome.results)
    (Path(args.out) / "effort.md").write_text(table + "\n", encoding="utf-8")
    print(table)


if __name__ == "__main__":
    main()
