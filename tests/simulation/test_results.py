"""The data files: confidence bands computed by hand, summary.json's shape, CSV columns."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from simulation.experiment import experiment_from_dict
from simulation.results import (
    episode_columns,
    mean_ci95,
    read_csv,
    summarize,
    write_results,
)
from simulation.runner import RunResult


def test_mean_and_gaussian_95_interval_by_hand():
    values = np.array([[1.0, 2.0], [3.0, 6.0]])
    mean, low, high = mean_ci95(values)
    # Sample sds: sqrt(2) and 2 sqrt(2); half widths 1.96 * sd / sqrt(2) = 1.96 and 3.92.
    assert mean.tolist() == [2.0, 4.0]
    assert low == pytest.approx([2.0 - 1.959964, 4.0 - 3.919928], abs=1e-6)
    assert high == pytest.approx([2.0 + 1.959964, 4.0 + 3.919928], abs=1e-6)


def test_one_run_has_no_interval():
    mean, low, high = mean_ci95(np.array([[5.0, 7.0]]))
    assert mean.tolist() == [5.0, 7.0]
    assert np.isnan(low).all() and np.isnan(high).all()


def _experiment(env="mountain_car"):
    return experiment_from_dict(
        {
            "env": env,
            "runs": 2,
            "episodes": 2,
            "eval_episodes": 2,
            "algorithms": [
                {"label": "A", "algorithm": "tamer"},
                {"label": "B", "algorithm": "sarsa"},
            ],
        }
    )


def _result(label, run, returns, evals, wall=1.0):
    episodes = [
        {"algorithm": label, "run": run, "episode": i, "return": r, "steps": 100}
        for i, r in enumerate(returns)
    ]
    # An evaluation episode is (return, steps, success[, truncated]); by default one of 200
    # steps ran out of time.
    evaluation = [
        {
            "algorithm": label,
            "run": run,
            "eval_episode": i,
            "return": r,
            "steps": s,
            "success": ok,
            "truncated": cut[0] if cut else s == 200,
        }
        for i, (r, s, ok, *cut) in enumerate(evals)
    ]
    return RunResult(label, run, episodes, evaluation, wall)


def test_summary_numbers_by_hand():
    results = [
        _result("A", 0, [-200.0, -150.0], [(-120.0, 120, True), (-200.0, 200, False)], 1.5),
        _result("A", 1, [-180.0, -130.0], [(-110.0, 110, True), (-130.0, 130, True)], 2.5),
        _result("B", 0, [-200.0, -200.0], [(-200.0, 200, False), (-200.0, 200, False)]),
        _result("C", 0, [-200.0], [(-199.0, 200, True, False)]),
    ]
    summary = summarize(_experiment(), results)
    assert summary["env"] == "mountain_car"
    a = summary["algorithms"]["A"]
    assert set(a) == {
        "train_return_mean",
        "train_return_ci95",
        "eval_return_mean",
        "eval_return_median",
        "eval_success_rate",
        "eval_no_goal_rate",
        "wall_time_s",
    }
    assert a["train_return_mean"] == [-190.0, -140.0]
    # sd of (-200, -180) is 10 sqrt(2); half width 1.96 * 10 sqrt(2) / sqrt(2) = 19.6.
    assert a["train_return_ci95"][0] == pytest.approx([-190.0 - 19.59964, -190.0 + 19.59964])
    assert a["eval_return_mean"] == pytest.approx((-120 - 200 - 110 - 130) / 4)
    assert a["eval_return_median"] == pytest.approx(-125.0)
    assert a["eval_success_rate"] == pytest.approx(0.75)
    assert a["eval_no_goal_rate"] == pytest.approx(0.25)  # one episode ran the full 200 steps
    assert a["wall_time_s"] == pytest.approx(4.0)
    b = summary["algorithms"]["B"]
    assert b["train_return_ci95"] == [[None, None], [None, None]]  # a single run
    assert b["eval_no_goal_rate"] == 1.0
    # The goal reached on the 200th step: the episode ended there, it did not run out of time.
    assert summary["algorithms"]["C"]["eval_no_goal_rate"] == 0.0


def test_success_rate_is_null_where_the_env_tells_no_success():
    results = [_result("A", 0, [-5.0], [(-3.0, 3, None)])]
    summary = summarize(_experiment("gridworld"), results)
    assert summary["algorithms"]["A"]["eval_success_rate"] is None
    assert summary["algorithms"]["A"]["eval_no_goal_rate"] == 0.0


def test_files_are_tidy(tmp_path):
    results = [
        _result("B", 0, [-200.0, -190.0], [(-200.0, 200, False)]),
        _result("A", 1, [-180.0, -130.0], [(-110.0, 110, True)]),
        _result("A", 0, [-200.0, -150.0], [(-120.0, 120, True)]),
    ]
    write_results(_experiment(), results, tmp_path)
    episodes = read_csv(tmp_path / "episodes.csv")
    assert list(episodes[0]) == episode_columns("mountain_car")
    # Ordered by the experiment's algorithms, then run, then episode.
    assert [(r["algorithm"], r["run"], r["episode"]) for r in episodes] == [
        ("A", "0", "0"),
        ("A", "0", "1"),
        ("A", "1", "0"),
        ("A", "1", "1"),
        ("B", "0", "0"),
        ("B", "0", "1"),
    ]
    evaluation = read_csv(tmp_path / "evaluation.csv")
    assert list(evaluation[0]) == [
        "algorithm",
        "run",
        "eval_episode",
        "return",
        "steps",
        "success",
        "truncated",
    ]
    assert evaluation[0]["success"] == "1" and evaluation[-1]["success"] == "0"
    assert evaluation[0]["truncated"] == "0" and evaluation[-1]["truncated"] == "1"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert list(summary) == ["env", "algorithms"]
    assert list(summary["algorithms"]) == ["A", "B"]
    assert not any(
        isinstance(x, float) and math.isnan(x)
        for s in summary["algorithms"].values()
        for x in s["train_return_mean"]
    )
