"""The four simulated user studies at the files' budgets, on a fresh seed (printed; set
COACHABLE_TEST_SEED to repeat one). Each asserts what docs/user-studies.md states as holding on
every seed it ran, with the margin those seeds showed; the findings the simulated participants do
not reproduce are asserted as not reproduced, so a change of the teacher model that starts
reproducing them shows here.

Mountain Car and the taxi take 1-2 minutes each on two cores; Lunar Lander 20-40 minutes.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from simulation.study_results import run_study
from simulation.user_study import load_study
from tests.envs.test_participants import fresh_seed

STUDIES = Path(__file__).resolve().parents[2] / "experiments" / "user_studies"

pytestmark = pytest.mark.slow


def simulate(name: str, out: Path) -> dict:
    study = load_study(STUDIES / f"{name}.toml").with_budget(seed=fresh_seed())
    content, computed, reused = run_study(study, out, workers=2, progress=False, figures=False)
    assert (computed, reused) == (sum(c["runs"] for c in content["conditions"].values()), 0)
    return content


def measure(content: dict, label: str, key: str) -> float:
    return content["conditions"][label]["measures"][key]["mean"]


def test_mountain_car_1(tmp_path: Path) -> None:
    content = simulate("mountain_car_1", tmp_path)
    # Reproduced: Advice's models reach the flag in most evaluation episodes, and Advice gains
    # more training reward than TAMER (not significantly at 0.01 with 15 pairs).
    assert measure(content, "Advice", "eval_success") >= 0.6
    assert measure(content, "Advice", "run_return") > measure(content, "TAMER", "run_return")
    # Not reproduced: the simulated participants' TAMER models do not fail as the thesis's did
    # (18.4 %).
    assert measure(content, "TAMER", "eval_success") >= 0.4
    for test in content["tests"]:
        assert test["n"] == 15


def test_mountain_car_2(tmp_path: Path) -> None:
    content = simulate("mountain_car_2", tmp_path)
    for label in ("Advice", "TAMER"):
        assert measure(content, label, "eval_success") >= 0.4
    # The rate falls within every run (fatigue), for both kinds alike.
    for test in content["tests"]:
        assert test["n"] == 15 and test["mean_a"] > test["mean_b"]


def test_taxi(tmp_path: Path) -> None:
    content = simulate("taxi", tmp_path)
    # Reproduced: Supervised Advice delivers all passengers more often than TAMER, at both paces.
    for pace in ("slow", "fast"):
        advice = measure(content, f"Supervised Advice {pace}", "train_success")
        assert advice > measure(content, f"TAMER {pace}", "train_success")
    for label in content["conditions"]:
        assert measure(content, label, "interactions") <= 20


@pytest.mark.parametrize("name", ["lunar_lander_expert", "lunar_lander_non_experts"])
def test_lunar_lander(name: str, tmp_path: Path) -> None:
    content = simulate(name, tmp_path)
    for label, condition in content["conditions"].items():
        assert condition["runs"] >= 1
        assert 0.0 <= measure(content, label, "eval_success") <= 1.0
    if name == "lunar_lander_expert":
        # Reproduced: Advice from the trainer alone lands far better than TAMER.
        assert measure(content, "Advice", "eval_return") > measure(content, "TAMER", "eval_return")
