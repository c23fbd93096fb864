"""The data an experiment leaves: tidy CSVs of every episode and a summary per algorithm.

``episodes.csv`` has one row per training episode (algorithm, run, episode, return, steps,
interactions by kind, success), ``evaluation.csv`` one per evaluation episode, and
``summary.json`` the numbers the thesis's figures show: the mean learning curve with its
Gaussian 95 % confidence band (thesis 5.2) and the evaluation's mean, median, success rate and
rate of episodes that ran out of time without reaching a goal.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from simulation.experiment import Experiment
from simulation.runner import RunResult, interaction_columns

Z95 = 1.959963984540054
"""The standard normal's 97.5 % quantile: mean +- Z95 * sd / sqrt(n) is the 95 % interval."""

EPISODE_COLUMNS = ("algorithm", "run", "episode", "return", "steps")
EVALUATION_COLUMNS = ("algorithm", "run", "eval_episode", "return", "steps", "success", "truncated")


def mean_ci95(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column of ``values`` (runs x episodes): mean, and the Gaussian 95 % interval.

    The interval is mean +- 1.96 s / sqrt(n) with s the sample standard deviation (ddof 1); with
    a single run it is undefined (NaN).
    """
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0]
    mean = values.mean(axis=0)
    if n < 2:
        nan = np.full_like(mean, np.nan)
        return mean, nan, nan
    half = Z95 * values.std(axis=0, ddof=1) / math.sqrt(n)
    return mean, mean - half, mean + half


def by_algorithm(
    experiment: Experiment, results: Iterable[RunResult]
) -> dict[str, list[RunResult]]:
    """Results grouped by algorithm label in the experiment's order, each sorted by run."""
    grouped: dict[str, list[RunResult]] = {spec.label: [] for spec in experiment.algorithms}
    for result in results:
        grouped.setdefault(result.algorithm, []).append(result)
    return {label: sorted(rs, key=lambda r: r.run) for label, rs in grouped.items() if rs}


def returns_matrix(results: Sequence[RunResult]) -> np.ndarray:
    """Training returns as runs x episodes."""
    return np.array([[row["return"] for row in r.episodes] for r in results], dtype=np.float64)


def _finite(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


def algorithm_summary(results: Sequence[RunResult], has_success: bool) -> dict:
    """The summary of one algorithm's runs."""
    mean, low, high = mean_ci95(returns_matrix(results))
    rows = [row for r in results for row in r.evaluation]
    returns = np.array([row["return"] for row in rows], dtype=np.float64)
    successes = [row["success"] for row in rows if row["success"] is not None]
    return {
        "train_return_mean": [float(x) for x in mean],
        "train_return_ci95": [[_finite(lo), _finite(hi)] for lo, hi in zip(low, high, strict=True)],
        "eval_return_mean": float(returns.mean()) if rows else None,
        "eval_return_median": float(np.median(returns)) if rows else None,
        "eval_success_rate": float(np.mean(successes)) if has_success and successes else None,
        # Cut off by the time limit, no goal reached (thesis 5.2.1); a goal on the last allowed
        # step is terminated, not truncated.
        "eval_no_goal_rate": float(np.mean([r["truncated"] for r in rows])) if rows else None,
        "wall_time_s": float(sum(r.wall_time_s for r in results)),
    }


def summarize(experiment: Experiment, results: Iterable[RunResult]) -> dict[str, Any]:
    """``{"env": ..., "algorithms": {label: summary}}`` as summary.json holds it."""
    from envs import study_info

    study = study_info(experiment.env_spec)
    grouped = by_algorithm(experiment, results)
    return {
        "env": experiment.env,
        "algorithms": {
            label: algorithm_summary(rs, study.has_success) for label, rs in grouped.items()
        },
    }


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return int(value)
    return value


def write_rows(path: Path, columns: Sequence[str], rows: Iterable[dict[str, Any]]) -> None:
    """A CSV with ``columns``; None is an empty cell, booleans are 0/1."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row.get(c)) for c in columns])


def episode_columns(env: Any) -> list[str]:
    """The columns of episodes.csv for ``env``."""
    return [*EPISODE_COLUMNS, *interaction_columns(env), "action_changes", "success"]


def write_results(experiment: Experiment, results: Sequence[RunResult], out: Path) -> dict:
    """Write episodes.csv, evaluation.csv and summary.json into ``out``; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    grouped = by_algorithm(experiment, results)
    ordered = [r for rs in grouped.values() for r in rs]
    write_rows(
        out / "episodes.csv",
        episode_columns(experiment.env_spec),
        (row for r in ordered for row in r.episodes),
    )
    write_rows(
        out / "evaluation.csv", EVALUATION_COLUMNS, (row for r in ordered for row in r.evaluation)
    )
    summary = summarize(experiment, ordered)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV written by :func:`write_rows`, as strings."""
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
