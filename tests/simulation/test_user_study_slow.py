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
    # Seeds 0-9: Advice's success 50-86 %, TAMER's 56-74 % (not the thesis's 18.4 %); Advice's
    # training reward per run ahead of TAMER's by 19-130 (mean 59, sd about 30), so a fresh
    # seed falls 40 behind with a probability well under 0.1 %.
    assert measure(content, "Advice", "eval_success") >= 0.35
    assert measure(content, "TAMER", "eval_success") >= 0.35
    assert measure(content, "Advice", "run_return") > measure(content, "TAMER", "run_return") - 40
    for test in content["tests"]:
        assert test["n"] == 15


def test_mountain_car_2(tmp_path: Path) -> None:
    content = simulate("mountain_car_2", tmp_path)
    for label in ("Advice", "TAMER"):
        assert measure(content, label, "eval_success") >= 0.35
    # Interaction falls from the first two to the last two episodes of a run (fatigue, and
    # shorter episodes at a rate per second), for both kinds alike: by a third or more on every
    # seed of 0-9.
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
        assert measure(content, label, "interactions") > 0
