"""One job: seeds, episode rows with interaction counts, evaluation, determinism."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import pytest

from envs.teachers.base import Interaction
from simulation.experiment import experiment_from_dict
from simulation.runner import (
    Job,
    action_changes,
    interaction_columns,
    interaction_counts,
    jobs_of,
    run_job,
    run_seeds,
)


def grid_experiment(**changes) -> object:
    data = {
        "env": "gridworld",
        "runs": 2,
        "episodes": 3,
        "eval_episodes": 2,
        "teacher": {"probability": 0.5},
        "algorithms": [
            {"label": "SARSA", "algorithm": "sarsa"},
            {"label": "TAMER", "algorithm": "tamer"},
            {"label": "Advice", "algorithm": "advice"},
        ],
    }
    data.update(changes)
    return experiment_from_dict(data)


def test_seeds_derive_from_experiment_seed_algorithm_and_run():
    a = run_seeds(0, "TAMER", 3)
    assert a == run_seeds(0, "TAMER", 3)
    # Every algorithm meets the same start states in a run ...
    b = run_seeds(0, "SARSA", 3)
    assert (a["train"], a["eval"]) == (b["train"], b["eval"])
    # ... but its own exploration and teacher draws.
    assert a["agent"] != b["agent"] and a["teacher"] != b["teacher"]
    assert run_seeds(0, "TAMER", 4)["train"] != a["train"]
    assert run_seeds(1, "TAMER", 3)["agent"] != a["agent"]
    assert len({a["train"], a["eval"], a["agent"], a["teacher"]}) == 4


def test_interaction_columns():
    assert interaction_columns("mountain_car") == [
        "feedback_good",
        "feedback_bad",
        "advice_left",
        "advice_none",
        "advice_right",
        "refused",
    ]
    # The taxi's participants may veto a step.
    assert interaction_columns("taxi")[-2:] == ["veto", "refused"]


def test_interaction_counts_by_kind():
    def record(accepted, **kw):
        return SimpleNamespace(interaction=Interaction(time=0.0, step=0, **kw), accepted=accepted)

    episode = SimpleNamespace(
        interactions=[
            record(True, kind="feedback", value=1),
            record(True, kind="feedback", value=1),
            record(True, kind="feedback", value=-1),
            record(True, kind="advice", action=2),
            record(False, kind="advice", action=0),
            record(True, kind="veto"),
        ]
    )
    counts = interaction_counts(episode, ["left", "none", "right"], veto=True)
    assert counts == {
        "feedback_good": 2,
        "feedback_bad": 1,
        "advice_left": 0,
        "advice_none": 0,
        "advice_right": 1,
        "veto": 1,
        "refused": 1,
    }


def test_action_changes():
    assert action_changes([0, 0, 2, 2, 0, 1]) == 3
    assert action_changes([1]) == 0
    assert action_changes([]) == 0


def test_jobs_are_algorithms_times_runs():
    experiment = grid_experiment()
    jobs = jobs_of(experiment)
    assert [(j.label, j.run) for j in jobs] == [
        ("SARSA", 0),
        ("SARSA", 1),
        ("TAMER", 0),
        ("TAMER", 1),
        ("Advice", 0),
        ("Advice", 1),
    ]


def test_a_job_trains_and_evaluates():
    experiment = grid_experiment()
    result = run_job(Job(experiment, "TAMER", 0))
    assert [row["episode"] for row in result.episodes] == [0, 1, 2]
    assert len(result.evaluation) == 2
    for row in result.episodes:
        # TAMER gets feedback only; each step is judged with probability 0.5.
        feedback = row["feedback_good"] + row["feedback_bad"]
        assert 0 < feedback <= row["steps"]
        assert sum(row[f"advice_{a}"] for a in ("up", "right", "down", "left")) == 0
        assert row["refused"] == 0
        assert row["success"] is None  # the gridworld does not report success
    sarsa = run_job(Job(experiment, "SARSA", 0))
    assert all(row["feedback_good"] + row["feedback_bad"] == 0 for row in sarsa.episodes)


def test_the_same_job_gives_the_same_numbers():
    experiment = grid_experiment()
    first = run_job(Job(experiment, "Advice", 1))
    second = run_job(Job(experiment, "Advice", 1))
    assert first.episodes == second.episodes
    assert first.evaluation == second.evaluation
    other_run = run_job(Job(experiment, "Advice", 0))
    assert other_run.episodes != first.episodes


def test_a_teacher_that_always_speaks_judges_every_step():
    experiment = grid_experiment(teacher={"probability": 1.0})
    result = run_job(Job(experiment, "TAMER", 0))
    for row in result.episodes:
        assert row["feedback_good"] + row["feedback_bad"] == row["steps"]


def test_the_interaction_limit_refuses_the_rest():
    experiment = grid_experiment(teacher={"probability": 1.0}, interaction_limit=3)
    result = run_job(Job(experiment, "Advice", 0))
    for row in result.episodes:
        accepted = sum(row[f"advice_{a}"] for a in ("up", "right", "down", "left"))
        assert accepted == min(3, row["steps"])
        assert row["refused"] == row["steps"] - accepted


def test_a_teacher_restricted_to_advice_gives_sim_no_feedback():
    experiment = experiment_from_dict(
        {
            "env": "mountain_car",
            "runs": 1,
            "episodes": 2,
            "eval_episodes": 0,
            "algorithms": [
                {"label": "Sim", "algorithm": "sim", "teacher": {"kinds": ["advice"]}},
            ],
        }
    )
    result = run_job(Job(experiment, "Sim", 0))
    assert sum(row["feedback_good"] + row["feedback_bad"] for row in result.episodes) == 0
    assert sum(row["advice_left"] + row["advice_right"] for row in result.episodes) > 0
    assert result.evaluation == []


def test_human_like_teacher_with_a_delay_lands_feedback_later():
    base = grid_experiment(teacher={"probability": 1.0})
    late = dataclasses.replace(
        base,
        teacher=dataclasses.replace(
            base.teacher, human={"delay": "uniform", "delay_low": 2.0, "delay_high": 2.0}
        ),
    )
    # Pressed 2 s (four 0.5 s steps) after the step was shown: the last four steps' presses
    # fall after the episode's end and are dropped.
    on_time = run_job(Job(base, "TAMER", 0)).episodes[0]
    delayed = run_job(Job(late, "TAMER", 0)).episodes[0]
    assert on_time["feedback_good"] + on_time["feedback_bad"] == on_time["steps"]
    given = delayed["feedback_good"] + delayed["feedback_bad"]
    assert given == max(delayed["steps"] - 4, 0)


@pytest.mark.parametrize("env", ["taxi", "mountain_car"])
def test_success_is_reported_where_the_env_tells_it(env):
    experiment = experiment_from_dict(
        {
            "env": env,
            "runs": 1,
            "episodes": 1,
            "eval_episodes": 1,
            "algorithms": [{"label": "Advice", "algorithm": "advice"}],
        }
    )
    result = run_job(Job(experiment, "Advice", 0))
    assert result.episodes[0]["success"] in (True, False)
    assert result.evaluation[0]["success"] in (True, False)
