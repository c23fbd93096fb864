"""The thesis's simulation results (5.2), from the shipped experiment files, on a fresh seed.

Every test draws its experiment seed afresh (or takes ``COACHABLE_TEST_SEED``, which every
failure message names so that it can be run again) and checks the claims of docs/results.md at
a tolerance the documented runs justify: where the documents count a rare outcome ("no fire in
1500 episodes"), the test allows as many runs with it as a binomial with the upper end of the
documented rate's interval exceeds with probability below ``RISK``; where they give a mean, the
test's mean must lie within four standard errors of it. The default suite runs fewer runs than
the documents; ``-m slow`` runs the full files on three consecutive seeds.
"""

from __future__ import annotations

import dataclasses
import os
import secrets
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from simulation.experiment import Experiment, load_experiment
from simulation.report import load_evidence
from simulation.simulate import run_experiment

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
DOCS = Path(__file__).resolve().parents[2] / "docs"
SEED = int(os.environ.get("COACHABLE_TEST_SEED") or secrets.randbelow(1_000_000))
"""The experiment seed of this test session: fresh unless COACHABLE_TEST_SEED is set."""
AGAIN = f"COACHABLE_TEST_SEED={SEED}"
RISK = 1e-4
"""The chance a correct implementation fails one tolerance check."""
SLOW_SEEDS = 3


def tolerated(runs: int, rate_high: float) -> int:
    """The most of ``runs`` runs that may show an outcome whose per-run rate is at most
    ``rate_high``: more happen with probability below :data:`RISK`."""
    from scipy.stats import binom

    return int(binom.ppf(1.0 - RISK, runs, rate_high))


def documented_runs(name: str, label: str, outcome: str) -> float:
    """The upper end of the 95 % interval of the share of documented runs with ``outcome``."""
    _, evidence = load_evidence(DOCS, name)
    return evidence.runs_with(label, outcome).high


def documented_band(name: str, label: str, number: str, runs: int) -> tuple[float, float]:
    """Where the mean of ``runs`` new runs of ``number`` lies: the documented runs' mean plus
    or minus four standard errors (of the new mean and of the documented one)."""
    _, evidence = load_evidence(DOCS, name)
    values = np.array(list(evidence.by_run(label, number).values()))
    sd = values.std(ddof=1)
    half = 4.0 * sd * np.sqrt(1.0 / runs + 1.0 / values.size)
    return float(values.mean() - half), float(values.mean() + half)


def reproduce(
    name: str,
    out: Path,
    runs: int | None = None,
    episodes: int | None = None,
    eval_episodes: int | None = None,
    only: tuple[str, ...] | None = None,
    episodes_of: dict[str, int] | None = None,
    seeds: int = 1,
    first: int | None = None,
) -> tuple[Experiment, dict]:
    """Run the shipped experiment ``name`` on ``seeds`` seeds from :data:`SEED` with a smaller
    budget; returns data per algorithm, the runs of every seed together."""
    print(AGAIN)
    experiment = load_experiment(EXPERIMENTS / f"{name}.toml")
    if only is not None:
        experiment = dataclasses.replace(
            experiment, algorithms=tuple(s for s in experiment.algorithms if s.label in only)
        )
    experiment = experiment.with_budget(runs, episodes, eval_episodes)
    if episodes_of:
        experiment = dataclasses.replace(
            experiment,
            algorithms=tuple(
                dataclasses.replace(s, episodes=episodes_of.get(s.label, s.episodes))
                for s in experiment.algorithms
            ),
        )
    data: dict[str, dict] = defaultdict(lambda: {"train": [], "eval": [], "rows": [], "runs": []})
    start = SEED if first is None else first
    for seed in range(start, start + seeds):
        seeded = dataclasses.replace(experiment, seed=seed)
        outcome = run_experiment(seeded, out / str(seed), progress=False, figures=False)
        for result in outcome.results:
            d = data[result.algorithm]
            d["train"].append([row["return"] for row in result.episodes])
            d["rows"].extend(result.episodes)
            d["eval"].extend(row["return"] for row in result.evaluation)
            d["runs"].append(result)
    for d in data.values():
        d["train"] = np.array(d["train"])
        d["eval"] = np.array(d["eval"])
    return experiment, dict(data)


def runs_with(data: dict, label: str, outcome) -> int:
    """How many of ``label``'s runs have an evaluation episode with ``outcome``."""
    return sum(1 for r in data[label]["runs"] if any(outcome(row) for row in r.evaluation))


# -- gridworld (5.2.1, figure 5.5) -----------------------------------------------------------

CHEST = 30.0
"""An episode returning more than this reached the chest (+50): the coins give at most 10 - 1."""
ORACLE_GRID = ("SRL", "Advice", "TAMER")


def at_chest(row) -> bool:
    return row["return"] > CHEST


def no_goal(row) -> bool:
    return bool(row["truncated"])


def check_gridworld(data: dict) -> None:
    runs = len(data["SARSA"]["runs"])
    for label in ORACLE_GRID:
        # The chest early: the runs' mean return of every episode after the 30th of 100, and
        # the evaluation, are above what the coins can give.
        assert data[label]["train"][:, 30:].mean() > CHEST, (label, AGAIN)
        assert data[label]["eval"].mean() > CHEST, (label, AGAIN)
        # SARSA ends worse than each of them.
        assert data["SARSA"]["eval"].mean() < data[label]["eval"].mean(), (label, AGAIN)
    # SARSA mostly settles on the lower goals: some of its runs find the chest (5 of 60
    # documented), as many as that rate allows. (With 5 runs the rate's upper end, 18 %, allows
    # all 5 at this risk; the 60 runs of the slow test allow 23.)
    allowed = tolerated(runs, documented_runs("gridworld", "SARSA", "chest"))
    assert runs_with(data, "SARSA", at_chest) <= allowed, AGAIN
    # Runs whose model fails to reach a goal (-200): none of 60 documented, for any algorithm.
    for label in ("SARSA", *ORACLE_GRID):
        allowed = tolerated(runs, documented_runs("gridworld", label, "no goal"))
        assert runs_with(data, label, no_goal) <= allowed, (label, AGAIN)


def test_gridworld(tmp_path):
    _, data = reproduce("gridworld", tmp_path, runs=5)
    check_gridworld(data)


@pytest.mark.slow
def test_gridworld_full(tmp_path):
    _, data = reproduce("gridworld", tmp_path, seeds=SLOW_SEEDS)
    check_gridworld(data)


# -- taxi (5.2.2, figure 5.6) ------------------------------------------------------------------


def check_taxi(data: dict) -> None:
    runs = len(data["SARSA"]["runs"])

    def allowed(label: str, outcome: str) -> int:
        return tolerated(runs, documented_runs("taxi", label, outcome))

    # Advice delivers all three passengers (15) in every evaluation episode, up to the runs the
    # documented rate allows; TAMER in most episodes.
    assert runs_with(data, "Advice", lambda r: r["return"] != 15.0) <= allowed("Advice", "not 15")
    assert runs_with(data, "TAMER", lambda r: r["return"] != 15.0) <= allowed("TAMER", "not 15")
    assert np.mean(data["TAMER"]["eval"] == 15.0) > 0.5, AGAIN
    # SARSA brings at most one passenger: its models end with 0, 1 or in a fire.
    assert runs_with(data, "SARSA", lambda r: r["return"] >= 3.0) <= allowed("SARSA", "two or more")
    # Fires are rare, not never: as many runs with one as the documented rate allows.
    for label in ("SARSA", "Advice", "TAMER"):
        fires = runs_with(data, label, lambda r: r["return"] == -15.0)
        assert fires <= allowed(label, "fire"), (label, fires, AGAIN)


def test_taxi(tmp_path):
    _, data = reproduce("taxi", tmp_path, runs=4)
    check_taxi(data)


@pytest.mark.slow
def test_taxi_full(tmp_path):
    _, data = reproduce("taxi", tmp_path, seeds=SLOW_SEEDS)
    check_taxi(data)


# -- Mountain Car without the environment's reward (5.2.3, figure 5.7) ------------------------

ORACLE_TAUGHT = ("TAMER", "Advice", "Advised TAMER")


def check_mountain_car(data: dict) -> None:
    runs = len(data["TAMER"]["runs"])
    for label in ORACLE_TAUGHT:
        # About -135 within a few episodes: the mean of episodes 6 to 20 lies where the
        # documented runs put it (their mean within four standard errors).
        early = data[label]["train"][:, 5:20].mean()
        low, high = documented_band("mountain_car", label, "train 6-20", runs)
        assert low < early < high and early > -160.0, (label, early, (low, high), AGAIN)
        # The oracle's advice is not optimal: SARSA's final models are better.
        assert data["SARSA"]["eval"].mean() > data[label]["eval"].mean(), (label, AGAIN)
    # ... while SARSA is still at -200 (no goal) in its first episodes.
    assert data["SARSA"]["train"][:, :20].mean() < -195.0, AGAIN


def test_mountain_car(tmp_path):
    _, data = reproduce(
        "mountain_car",
        tmp_path,
        runs=4,
        episodes=20,
        eval_episodes=10,
        only=("SARSA", *ORACLE_TAUGHT),
        episodes_of={"SARSA": 300},
    )
    check_mountain_car(data)


@pytest.mark.slow
def test_mountain_car_full(tmp_path):
    _, data = reproduce("mountain_car", tmp_path, seeds=SLOW_SEEDS)
    check_mountain_car(data)


# -- Mountain Car with the environment's reward (5.2.3, figure 5.8) ---------------------------

WITH_REWARD = (
    "SARSA",
    "SRL",
    "Sim TAMER",
    "Sim Advice",
    "Sim",
    "Sim TAMER (CS)",
    "Sim Advice (CS)",
)
SIMULTANEOUS = ("Sim TAMER", "Sim Advice", "Sim")


def flicker(data: dict, label: str) -> float:
    """Action changes per step over all training episodes."""
    rows = data[label]["rows"]
    return sum(r["action_changes"] for r in rows) / sum(r["steps"] for r in rows)


def check_mountain_car_reward(data: dict) -> None:
    # (No band around the documented means here: near the floor of -200 a run that learns
    # early is a heavy tail that a normal band over 9 documented runs does not cover.)
    early = {label: data[label]["train"][:, :50].mean() for label in WITH_REWARD}
    # The oracle speeds training up against SARSA (by 25-40 points documented, some 3.5
    # standard errors of a 3-run difference for Sim TAMER, the slowest) ...
    for label in SIMULTANEOUS:
        assert early[label] > early["SARSA"], (label, early, AGAIN)
    # ... SRL does not (sparse advice cannot keep the car's momentum).
    assert early["SRL"] < early["SARSA"] + 10, (early, AGAIN)
    # Control Sharing (C = 2) switches between the models' actions more often than Action
    # Biasing (about twice documented) and gives up part of the speed-up.
    for cs, ab in (("Sim TAMER (CS)", "Sim TAMER"), ("Sim Advice (CS)", "Sim Advice")):
        assert flicker(data, cs) > 1.3 * flicker(data, ab), (cs, AGAIN)


def test_mountain_car_reward(tmp_path):
    _, data = reproduce(
        "mountain_car_reward", tmp_path, runs=3, episodes=50, eval_episodes=5, only=WITH_REWARD
    )
    check_mountain_car_reward(data)


@pytest.mark.slow
def test_mountain_car_reward_full(tmp_path):
    _, data = reproduce("mountain_car_reward", tmp_path, seeds=SLOW_SEEDS)
    check_mountain_car_reward(data)


# -- the SARSA(lambda) baseline against the textbook -----------------------------------------


def solved_at(returns: np.ndarray, window: int = 100, threshold: float = -110.0) -> int | None:
    """The first episode (1-based) whose trailing ``window``-episode mean reaches ``threshold``."""
    mean = returns.mean(axis=0)
    if mean.size < window:
        return None
    trailing = np.convolve(mean, np.ones(window) / window, mode="valid")
    hits = np.flatnonzero(trailing >= threshold)
    return int(hits[0]) + window if hits.size else None


def test_solved_at_by_hand():
    returns = np.array([[-200.0] * 3 + [-100.0] * 3])
    # Trailing means of 2: -200, -200, -150, -100, -100 at episodes 2..6.
    assert solved_at(returns, window=2, threshold=-150.0) == 4
    assert solved_at(returns, window=2, threshold=-99.0) is None


def test_sarsa_textbook(tmp_path):
    _, data = reproduce(
        "mountain_car_sarsa",
        tmp_path,
        runs=4,
        episodes=280,
        eval_episodes=0,
        only=("SARSA(λ) α = 0.5/8",),
    )
    # Single runs cross between about episode 140 and 290: the mean curve of 4 runs lies within
    # about 3.5 of its standard errors (some 18 episodes) of the textbook's 200-220.
    episode = solved_at(data["SARSA(λ) α = 0.5/8"]["train"])
    assert episode is not None and 150 <= episode <= 270, (episode, AGAIN)


@pytest.mark.slow
def test_sarsa_textbook_full(tmp_path):
    # 20 runs per seed: the mean curve's crossing has a standard error of some 8 episodes.
    for seed in range(SEED, SEED + SLOW_SEEDS):
        _, data = reproduce(
            "mountain_car_sarsa", tmp_path / str(seed), only=("SARSA(λ) α = 0.5/8",), first=seed
        )
        episode = solved_at(data["SARSA(λ) α = 0.5/8"]["train"])
        assert episode is not None and 180 <= episode <= 240, (episode, AGAIN)


# -- Lunar Lander: every algorithm of the file runs -------------------------------------------


def test_lunar_lander_runs(tmp_path):
    experiment, data = reproduce("lunar_lander", tmp_path, runs=1, episodes=1, eval_episodes=1)
    for spec in experiment.algorithms:
        assert data[spec.label]["train"].shape == (1, 1)
        (result,) = data[spec.label]["runs"]
        assert [row["success"] for row in result.evaluation] in ([False], [True])
