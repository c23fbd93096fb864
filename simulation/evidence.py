"""What a claim is computed from: every run's numbers, by algorithm and experiment seed.

``Evidence.from_results(experiment, results_by_seed)`` reduces each run to a few numbers
(:func:`run_numbers`: mean training returns over episode windows, the evaluation return,
evaluation outcomes by kind, interactions and action changes per step) and each seed's mean
curve to the episode at which it crosses a threshold. Those numbers are what
``docs/results/<experiment>.json`` keeps and what the claims of :mod:`simulation.reproductions`
are computed from; a run computed again must give the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from simulation.claims import Comparison, Count, Estimate, count, over_seeds, paired
from simulation.preference_queries import EFFORT_COLUMNS
from simulation.runner import RunResult

Window = tuple[int, int | None]
"""Training episodes ``[start, end)`` as a slice (``(-50, None)``: the last 50)."""
Outcome = Callable[[Mapping[str, Any]], bool]
"""Whether an evaluation episode (its row) has some outcome (reached the chest, a fire)."""

NOT_INTERACTIONS = {
    "algorithm",
    "run",
    "episode",
    "return",
    "steps",
    "action_changes",
    "success",
    *EFFORT_COLUMNS,
}
"""Columns of an episode row that count no interaction (the effort columns sum them up)."""


def interactions(row: Mapping[str, Any]) -> int:
    """The accepted interactions of a training episode's row (every count but refusals)."""
    return sum(int(v) for k, v in row.items() if k not in NOT_INTERACTIONS and k != "refused")


def run_numbers(
    result: RunResult, windows: Mapping[str, Window], outcomes: Mapping[str, Outcome]
) -> dict[str, float]:
    """One run reduced to the numbers claims are made of."""
    returns = np.array([row["return"] for row in result.episodes], dtype=np.float64)
    steps = sum(row["steps"] for row in result.episodes)
    numbers: dict[str, float] = {
        "train": float(returns.mean()),
        "interactions": float(np.mean([interactions(r) for r in result.episodes])),
        "flicker": sum(r["action_changes"] for r in result.episodes) / max(steps, 1),
    }
    for name, (start, end) in windows.items():
        numbers[f"train {name}"] = float(returns[start:end].mean())
    evaluation = result.evaluation
    if evaluation:
        numbers["eval"] = float(np.mean([row["return"] for row in evaluation]))
        numbers["eval episodes"] = float(len(evaluation))
        for name, outcome in outcomes.items():
            numbers[f"eval {name}"] = float(sum(1 for row in evaluation if outcome(row)))
    return {k: round(v, 6) for k, v in numbers.items()}


def first_episode_above(
    curve: Sequence[float] | np.ndarray, threshold: float, window: int = 1
) -> int | None:
    """The first episode (1-based) whose trailing ``window``-episode mean reaches ``threshold``."""
    curve = np.asarray(curve, dtype=np.float64)
    if curve.size < window:
        return None
    trailing = np.convolve(curve, np.ones(window) / window, mode="valid")
    hits = np.flatnonzero(trailing >= threshold)
    return int(hits[0]) + window if hits.size else None


@dataclass(frozen=True)
class Crossing:
    """A seed statistic: where the mean learning curve first reaches ``threshold``."""

    threshold: float
    window: int = 1
    """Over the trailing mean of this many episodes (100: gymnasium's 'solved')."""


@dataclass
class Evidence:
    """Per algorithm and seed: each run's numbers, and the seed's curve crossings."""

    runs: dict[str, dict[int, list[dict[str, float]]]] = field(default_factory=dict)
    """label -> seed -> one dict of numbers per run, in run order."""
    seeds: dict[str, dict[int, dict[str, float | None]]] = field(default_factory=dict)
    """label -> seed -> curve statistics (crossings: an episode, or None if never)."""

    @classmethod
    def from_results(
        cls,
        results: Mapping[int, Iterable[RunResult]],
        windows: Mapping[str, Window] | None = None,
        outcomes: Mapping[str, Outcome] | None = None,
        crossings: Mapping[str, Crossing] | None = None,
    ) -> Evidence:
        """The evidence of ``results`` (experiment seed -> that seed's runs)."""
        evidence = cls()
        for seed, seed_results in results.items():
            by_label: dict[str, list[RunResult]] = {}
            for result in seed_results:
                by_label.setdefault(result.algorithm, []).append(result)
            for label, runs in by_label.items():
                runs = sorted(runs, key=lambda r: r.run)
                evidence.runs.setdefault(label, {})[seed] = [
                    run_numbers(r, windows or {}, outcomes or {}) for r in runs
                ]
                curve = np.mean([[row["return"] for row in r.episodes] for r in runs], axis=0)
                evidence.seeds.setdefault(label, {})[seed] = {
                    name: first_episode_above(curve, c.threshold, c.window)
                    for name, c in (crossings or {}).items()
                }
        return evidence

    # -- reading ------------------------------------------------------------------------------

    @property
    def seed_list(self) -> list[int]:
        """The experiment seeds, ascending."""
        return sorted({s for by_seed in self.runs.values() for s in by_seed})

    def labels(self) -> list[str]:
        """The algorithms, in the experiment's order."""
        return list(self.runs)

    def per_seed(self, label: str, number: str) -> list[float]:
        """Each seed's mean over its runs of ``number``."""
        return [
            math.fsum(r[number] for r in runs) / len(runs)
            for _, runs in sorted(self.runs[label].items())
        ]

    def by_run(self, label: str, number: str) -> dict[tuple[int, int], float]:
        """``number`` of every run, keyed by (seed, run)."""
        return {
            (seed, i): r[number]
            for seed, runs in self.runs[label].items()
            for i, r in enumerate(runs)
        }

    def estimate(self, label: str, number: str, bounds: tuple[float, float] | None = None):
        """The mean over seeds of ``number`` with its 95 % interval."""
        return over_seeds(self.per_seed(label, number), bounds)

    def share(self, label: str, outcome: str) -> Estimate:
        """The share of evaluation episodes with ``outcome``: per seed, then over seeds."""
        values = []
        for _, runs in sorted(self.runs[label].items()):
            k = sum(r[f"eval {outcome}"] for r in runs)
            n = sum(r["eval episodes"] for r in runs)
            values.append(k / n)
        return over_seeds(values, (0.0, 1.0))

    def count(self, label: str, outcome: str) -> Count:
        """Evaluation episodes with ``outcome`` among all of ``label``'s, over every seed."""
        k = n = 0
        for runs in self.runs[label].values():
            k += int(sum(r[f"eval {outcome}"] for r in runs))
            n += int(sum(r["eval episodes"] for r in runs))
        return count([True] * k + [False] * (n - k))

    def runs_with(self, label: str, outcome: str) -> Count:
        """Runs with at least one evaluation episode of ``outcome``, over every seed."""
        return count(r[f"eval {outcome}"] > 0 for runs in self.runs[label].values() for r in runs)

    def compare(self, a: str, b: str, number: str) -> Comparison:
        """``a`` against ``b`` run by run on ``number``."""
        return paired(self.by_run(a, number), self.by_run(b, number))

    def crossing(self, label: str, name: str) -> list[float | None]:
        """Each seed's crossing ``name`` (None where the mean curve never crossed)."""
        return [stats[name] for _, stats in sorted(self.seeds[label].items())]

    # -- storing ------------------------------------------------------------------------------

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (seeds as strings, as JSON keys are)."""
        return {
            "runs": {
                label: {str(s): runs for s, runs in sorted(by_seed.items())}
                for label, by_seed in self.runs.items()
            },
            "curves": {
                label: {str(s): stats for s, stats in sorted(by_seed.items())}
                for label, by_seed in self.seeds.items()
            },
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Evidence:
        """The evidence :meth:`to_json` stored."""
        return cls(
            runs={
                label: {int(s): list(runs) for s, runs in by_seed.items()}
                for label, by_seed in data["runs"].items()
            },
            seeds={
                label: {int(s): dict(stats) for s, stats in by_seed.items()}
                for label, by_seed in data["curves"].items()
            },
        )


def crossing_estimate(values: Sequence[float | None]) -> tuple[Estimate | None, int]:
    """The crossings' estimate over the seeds that crossed, and how many never did."""
    crossed = [float(v) for v in values if v is not None]
    return (over_seeds(crossed) if crossed else None), len(values) - len(crossed)
