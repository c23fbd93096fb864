"""Simulated user studies: the session plan, the command, the thesis's tests, bad files.

The full studies, with the thesis's participants and budgets, run behind ``slow``
(tests/simulation/test_user_study_slow.py); here one study runs through the command with two
participants and a tiny budget.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from coachable.cli import main
from simulation.experiment import ExperimentError, load_experiment
from simulation.results import read_csv
from simulation.runner import RunResult, jobs_of, run_job
from simulation.study_results import mean_interval, run_test
from simulation.user_study import (
    StudyTest,
    load_study,
    session_order,
    session_plan,
    study_from_dict,
)

STUDIES = Path(__file__).resolve().parents[2] / "experiments" / "user_studies"
MOUNTAIN_CAR_1 = STUDIES / "mountain_car_1.toml"


def minimal(**changes) -> dict:
    data = {
        "env": "gridworld",
        "participants": 2,
        "runs": 2,
        "episodes": 3,
        "eval_episodes": 1,
        "conditions": [
            {"label": "Advice", "algorithm": "advice"},
            {"label": "TAMER", "algorithm": "tamer"},
        ],
    }
    data.update(changes)
    return data


def study_files() -> list:
    """Every user-study file; the Lunar Lander ones build torch networks (slow to load)."""
    return [
        pytest.param(path, id=path.stem, marks=[pytest.mark.slow] if "lunar" in path.stem else [])
        for path in sorted(STUDIES.glob("*.toml"))
    ]


@pytest.mark.parametrize("path", study_files())
def test_every_study_file_loads(path: Path) -> None:
    study = load_study(path)
    assert study.participants >= 1 and study.conditions
    for label, numbers in study.thesis.items():
        assert label in study.labels and numbers


def test_a_participant_does_the_conditions_in_sequence_and_tires_across_them() -> None:
    study = study_from_dict(minimal(order="random", participants=20))
    orders = {tuple(session_order(study, i)) for i in range(20)}
    assert orders == {("Advice", "TAMER"), ("TAMER", "Advice")}
    for i in range(20):
        plan = session_plan(study, i)
        # Both runs of the first condition, then both of the second.
        assert [job.label for job in plan] == [
            label for label in session_order(study, i) for _ in "ab"
        ]
        starts = [job.experiment.teacher.human["session_episode"] for job in plan]
        assert starts == [0, 3, 6, 9]
        # Participant i's r-th run has run number 2i + r in both conditions: the same start
        # states, so the thesis's pairing of the two conditions holds.
        assert sorted(job.run for job in plan) == [2 * i, 2 * i, 2 * i + 1, 2 * i + 1]
        rates = {job.experiment.teacher.human["sparsity"] for job in plan}
        assert len(rates) == 1  # one person, one rate (both conditions have the same pace)


def test_fixed_order_is_the_listed_one() -> None:
    study = study_from_dict(minimal(order="fixed"))
    assert all(session_order(study, i) == ["Advice", "TAMER"] for i in range(2))


def test_the_interaction_limit_is_the_participant_budget() -> None:
    study = load_study(STUDIES / "taxi.toml")
    for job in session_plan(study, 0):
        assert job.experiment.teacher.human["budget"] == 20
        assert job.experiment.interaction_limit == 20
    paces = {job.label: job.experiment.teacher.human["sparsity"] for job in session_plan(study, 0)}
    assert paces["TAMER slow"] == pytest.approx(paces["TAMER fast"] * 1.2 / 0.8)


def _result(label: str, run: int, returns: list[float]) -> RunResult:
    rows = [{"return": r, "feedback_good": 1, "feedback_bad": 0, "success": None} for r in returns]
    return RunResult(label, run, episodes=rows)


def test_paired_test_pairs_by_run_and_reads_the_sign() -> None:
    # A beats B in all six pairs: the exact two-sided p of the signed-rank test is 2 / 2^6.
    results = [_result("A", r, [r + 10.0, 0.0]) for r in range(6)]
    results += [_result("B", r, [float(r), 0.0]) for r in range(6)]
    results.append(_result("B", 99, [-50.0, 0.0]))  # no partner: left out
    test = run_test(StudyTest("reward", "run_return", a="A", b="B"), results)
    assert test["n"] == 6
    assert test["p"] == pytest.approx(2 / 64)
    assert test["mean_a"] - test["mean_b"] == pytest.approx(10.0)


def test_first_against_last_episodes() -> None:
    results = [
        RunResult("A", r, episodes=[{"return": 0, "advice_left": n} for n in (5, 4, 3, 2, 1, 0)])
        for r in range(5)
    ]
    test = run_test(StudyTest("less", "interactions", condition="A", first=2), results)
    assert (test["mean_a"], test["mean_b"], test["n"]) == (9.0, 1.0, 5)
    assert test["p"] == pytest.approx(2 / 32)


def test_the_command_runs_a_small_study_and_resumes(tmp_path: Path, capsys) -> None:
    out = tmp_path / "mc1"
    args = ["simulate-study", str(MOUNTAIN_CAR_1), "--out", str(out), "--participants", "2"]
    args += ["--runs", "1", "--episodes", "2", "--eval-episodes", "2", "--workers", "1"]
    assert main([*args, "--quiet", "--no-figures"]) == 0
    printed = capsys.readouterr()
    assert "(seed 0): 2 participants, 4 runs computed, 0 reused" in printed.err
    assert "(90.2%)" in printed.out and "thesis p = 0.00081" in printed.out
    content = json.loads((out / "study.json").read_text())
    assert [p["participant"] for p in content["participants"]] == [1, 2]
    assert content["conditions"]["TAMER"]["runs"] == 2
    assert content["conditions"]["TAMER"]["thesis"]["eval_success"] == 0.184
    for test in content["tests"]:
        assert test["n"] == 2 and 0.0 <= test["p"] <= 1.0
    rows = read_csv(out / "episodes.csv")
    assert len(rows) == 2 * 2 * 2  # participants x conditions x episodes
    for participant in ("1", "2"):
        mine = [r for r in rows if r["participant"] == participant]
        order = content["participants"][int(participant) - 1]["order"]
        assert {r["algorithm"]: r["position"] for r in mine} == {order[0]: "1", order[1]: "2"}
    assert len(read_csv(out / "evaluation.csv")) == 2 * 2 * 2
    assert json.loads((out / "summary.json").read_text())["algorithms"].keys() == {
        "Advice",
        "TAMER",
    }
    assert main([*args, "--quiet", "--no-figures"]) == 0
    assert "2 participants, 0 runs computed, 4 reused" in capsys.readouterr().err


def test_with_the_oracle_the_taxi_pace_changes_nothing() -> None:
    experiment = load_experiment(STUDIES.parent / "taxi_user_study.toml")
    slow = experiment.with_budget(runs=2, episodes=3, eval_episodes=3)
    fast = dataclasses.replace(slow, step_wait=0.8)
    assert slow.step_wait == 1.2
    for job_slow, job_fast in zip(jobs_of(slow), jobs_of(fast), strict=True):
        a, b = run_job(job_slow), run_job(job_fast)
        assert a.episodes == b.episodes and a.evaluation == b.evaluation
        assert (
            max(
                sum(v for k, v in row.items() if k.startswith(("feedback_", "advice_")))
                for row in a.episodes
            )
            <= 20
        )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"participant": 5}, "participant: unknown key \\(did you mean 'participants'"),
        ({"order": "shuffled"}, "order: expected one of fixed, random"),
        ({"population": {"rate": 1}}, "population: unknown participants setting 'rate'"),
        (
            {"tests": [{"name": "x", "measure": "run_return", "a": "TAMER", "b": "SARSA"}]},
            "tests\\[0\\].b: no condition labelled 'SARSA'",
        ),
        (
            {"tests": [{"name": "x", "measure": "reward", "condition": "TAMER"}]},
            "tests\\[0\\].measure: expected one of",
        ),
        (
            {"conditions": [{"label": "A", "algorithm": "advice", "thesis": {"succes": 1}}]},
            "conditions\\[0\\].thesis.succes: expected one of",
        ),
        (
            {"conditions": [{"label": "A", "algorithm": "advise"}]},
            "conditions\\[0\\].*algorithm: expected one of",
        ),
    ],
)
def test_bad_study_files_name_the_key(change: dict, message: str) -> None:
    with pytest.raises(ExperimentError, match=message):
        study_from_dict(minimal(**change), source="study.toml")


def test_interval_is_gaussian_but_stays_within_the_runs_values() -> None:
    # Five runs, one success in five: mean 0.2, half-width 1.96 * 0.447 / sqrt(5) = 0.392.
    entry = mean_interval([0.0, 0.0, 0.0, 0.0, 1.0])
    assert entry["mean"] == pytest.approx(0.2)
    assert entry["ci95"] == pytest.approx([0.0, 0.2 + 1.959964 * np.sqrt(0.2) / np.sqrt(5)])
    assert mean_interval([3.0])["ci95"] is None
