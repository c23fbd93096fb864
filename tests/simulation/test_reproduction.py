"""The thesis's simulation results (5.2), from the shipped experiment files.

Each claim runs on a reduced number of runs in the default suite; the full experiments (20 runs)
check the same claims behind ``-m slow``. docs/results.md holds the full numbers.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from simulation.experiment import Experiment, load_experiment
from simulation.simulate import run_experiment

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"


def reproduce(
    name: str,
    out: Path,
    runs: int | None = None,
    episodes: int | None = None,
    eval_episodes: int | None = None,
    only: tuple[str, ...] | None = None,
    episodes_of: dict[str, int] | None = None,
) -> tuple[Experiment, dict]:
    """Run the shipped experiment ``name`` with a smaller budget; returns data per algorithm."""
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
    outcome = run_experiment(experiment, out, progress=False, figures=False)
    data: dict[str, dict] = defaultdict(lambda: {"train": [], "eval": [], "rows": []})
    for result in outcome.results:
        data[result.algorithm]["train"].append([row["return"] for row in result.episodes])
        data[result.algorithm]["rows"].extend(result.episodes)
        data[result.algorithm]["eval"].extend(row["return"] for row in result.evaluation)
    for d in data.values():
        d["train"] = np.array(d["train"])
        d["eval"] = np.array(d["eval"])
    return experiment, {**data, "summary": outcome.summary["algorithms"]}


# -- gridworld (5.2.1, figure 5.5) -----------------------------------------------------------

CHEST = 30.0
"""An episode returning more than this reached the chest (+50): the coins give at most 10 - 1."""


def check_gridworld(data: dict) -> None:
    for label in ("SRL", "Advice", "TAMER"):
        # Reach the chest early: every episode after the 30th of 100 on average, in every run.
        assert data[label]["train"][:, 30:].mean(axis=1).min() > CHEST, label
        assert data[label]["eval"].mean() > CHEST, label
    sarsa = data["SARSA"]
    # SARSA settles on the lower goals: no trained SARSA model goes for the chest ...
    assert sarsa["eval"].max() < CHEST
    assert sarsa["train"][:, -20:].mean() < CHEST
    # ... and ends worse than each of the oracle-taught algorithms.
    for label in ("SRL", "Advice", "TAMER"):
        assert sarsa["eval"].mean() < data[label]["eval"].mean() - 20
    # TAMER's learned model never fails to reach a goal (-200) in evaluation.
    assert data["summary"]["TAMER"]["eval_no_goal_rate"] == 0.0
    assert (data["TAMER"]["eval"] > -200).all()


def test_gridworld(tmp_path):
    _, data = reproduce("gridworld", tmp_path, runs=5)
    check_gridworld(data)


@pytest.mark.slow
def test_gridworld_full(tmp_path):
    _, data = reproduce("gridworld", tmp_path)
    check_gridworld(data)


# -- taxi (5.2.2, figure 5.6) ------------------------------------------------------------------


def check_taxi(data: dict) -> None:
    # Advice delivers all three passengers (15) in every evaluation episode, TAMER in most.
    assert (data["Advice"]["eval"] == 15.0).all()
    assert np.mean(data["TAMER"]["eval"] == 15.0) >= 0.8
    # SARSA brings at most one passenger: its models end with 0 (none delivered) or 1.
    assert set(np.unique(data["SARSA"]["eval"])) <= {0.0, 1.0}
    # All of them avoid the fires (-15) in evaluation.
    for label in ("SARSA", "Advice", "TAMER"):
        assert (data[label]["eval"] != -15.0).all(), label


def test_taxi(tmp_path):
    _, data = reproduce("taxi", tmp_path, runs=4)
    check_taxi(data)


@pytest.mark.slow
def test_taxi_full(tmp_path):
    _, data = reproduce("taxi", tmp_path)
    check_taxi(data)


# -- Mountain Car without the environment's reward (5.2.3, figure 5.7) ------------------------

ORACLE_TAUGHT = ("TAMER", "Advice", "Advised TAMER")


def check_mountain_car(data: dict) -> None:
    for label in ORACLE_TAUGHT:
        # About -135 within a few episodes: the mean of episodes 6 to 20.
        early = data[label]["train"][:, 5:20].mean()
        assert -150.0 < early < -120.0, (label, early)
        # The oracle's advice is not optimal: SARSA's final models are better.
        assert data["SARSA"]["eval"].mean() > data[label]["eval"].mean(), label
    # ... while SARSA is still at -200 (no goal) in its first episodes.
    assert data["SARSA"]["train"][:, :20].mean() < -195.0


def test_mountain_car(tmp_path):
    _, data = reproduce(
        "mountain_car",
        tmp_path,
        runs=4,
        episodes=20,
        eval_episodes=10,
        episodes_of={"SARSA": 300},
    )
    check_mountain_car(data)


@pytest.mark.slow
def test_mountain_car_full(tmp_path):
    _, data = reproduce("mountain_car", tmp_path)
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


def flicker(data: dict, label: str) -> float:
    """Action changes per step over all training episodes."""
    rows = data[label]["rows"]
    return sum(r["action_changes"] for r in rows) / sum(r["steps"] for r in rows)


def check_mountain_car_reward(data: dict, episodes: int) -> None:
    speed = {label: data[label]["train"][:, :episodes].mean() for label in WITH_REWARD}
    # Sim Advice and Sim learn fastest, Sim TAMER faster than SARSA ...
    assert speed["Sim"] > speed["Sim TAMER"] and speed["Sim Advice"] > speed["Sim TAMER"]
    assert speed["Sim TAMER"] > speed["SARSA"] + 5
    # ... SRL no better than SARSA (sparse advice cannot keep the car's momentum).
    assert speed["SRL"] < speed["SARSA"] + 5
    # Control Sharing switches between the models' actions at least twice as often as Action
    # Biasing, and loses the speed-up: in the first 50 episodes it does no better than SARSA.
    early = {label: data[label]["train"][:, :50].mean() for label in WITH_REWARD}
    for cs, ab in (("Sim TAMER (CS)", "Sim TAMER"), ("Sim Advice (CS)", "Sim Advice")):
        assert flicker(data, cs) > 2 * flicker(data, ab)
        assert early[cs] < early["SARSA"] + 5
        assert early[cs] < early[ab] - 8


def test_mountain_car_reward(tmp_path):
    _, data = reproduce(
        "mountain_car_reward", tmp_path, runs=3, episodes=50, eval_episodes=5, only=WITH_REWARD
    )
    check_mountain_car_reward(data, 50)


@pytest.mark.slow
def test_mountain_car_reward_full(tmp_path):
    _, data = reproduce("mountain_car_reward", tmp_path)
    check_mountain_car_reward(data, 150)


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
    episode = solved_at(data["SARSA(λ) α = 0.5/8"]["train"])
    assert episode is not None and 170 <= episode <= 250, episode


@pytest.mark.slow
def test_sarsa_textbook_full(tmp_path):
    _, data = reproduce("mountain_car_sarsa", tmp_path)
    episode = solved_at(data["SARSA(λ) α = 0.5/8"]["train"])
    assert episode is not None and 190 <= episode <= 230, episode


# -- Lunar Lander: every algorithm of the file runs -------------------------------------------


def test_lunar_lander_runs(tmp_path):
    experiment, data = reproduce("lunar_lander", tmp_path, runs=1, episodes=1, eval_episodes=1)
    for spec in experiment.algorithms:
        assert data[spec.label]["train"].shape == (1, 1)
        assert data["summary"][spec.label]["eval_success_rate"] in (0.0, 1.0)
