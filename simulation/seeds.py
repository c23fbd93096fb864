"""One experiment over several experiment seeds: each seed is a full, resumable run of the file.

A claim about an experiment rests on more than one seed: ``run_over_seeds(experiment, [0, 1,
2], "results/gridworld")`` runs the file once per seed into ``results/gridworld/seed-<s>/``
(each an ordinary ``coachable simulate`` output, resumed from what it holds), and returns the
runs of every seed for :mod:`simulation.claims`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from simulation.experiment import Experiment
from simulation.runner import RunResult

SEEDS = 3
"""Experiment seeds a regeneration runs by default: the file's seed and the next two."""


def seeds_of(experiment: Experiment, count: int = SEEDS, first: int | None = None) -> list[int]:
    """``count`` consecutive experiment seeds from ``first`` (None: the file's seed)."""
    if count < 1:
        raise ValueError(f"seeds: expected at least 1, got {count}")
    start = experiment.seed if first is None else first
    return list(range(start, start + count))


def seed_dir(out: str | Path, seed: int) -> Path:
    """Where the run of one experiment seed is kept inside ``out``."""
    return Path(out) / f"seed-{seed}"


def run_over_seeds(
    experiment: Experiment,
    seeds: Sequence[int],
    out: str | Path,
    figures_seed: int | None = None,
    **options: Any,
) -> dict[int, list[RunResult]]:
    """Run ``experiment`` once per seed into ``out/seed-<s>``; the results by seed.

    Figures are drawn for ``figures_seed`` only (None: none); ``options`` go to
    :func:`simulation.simulate.run_experiment` (backend, workers, progress, fresh).
    """
    from simulation.simulate import run_experiment

    results: dict[int, list[RunResult]] = {}
    for seed in seeds:
        seeded = dataclasses.replace(experiment, seed=seed)
        outcome = run_experiment(
            seeded, seed_dir(out, seed), figures=seed == figures_seed, **options
        )
        results[seed] = outcome.results
    return results
