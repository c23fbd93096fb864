"""Study specifications and condition orders."""

from __future__ import annotations

import itertools

import pytest
from pydantic import ValidationError

from server.participants.flow import study_flow
from server.participants.service import balanced_latin_square
from server.studies.spec import ConditionSpec, StudySpec


def condition(**fields):
    base = {"name": "c", "env": "mountain_car", "algorithm": "advice", "interaction": "advice"}
    return ConditionSpec(**{**base, **fields})


def test_env_defaults_fill_the_pace_and_the_limit():
    resolved = condition().resolved()
    assert resolved["step_wait_ms"] == 68
    assert resolved["interaction_limit"] is None
    assert condition(interaction_limit=20, step_wait_ms=800).resolved()["interaction_limit"] == 20


@pytest.mark.parametrize(
    ("fields", "says"),
    [
        ({"env": "pong"}, "env: no environment 'pong'"),
        ({"algorithm": "magic"}, "algorithm: unknown algorithm 'magic'"),
        ({"algorithm": "tamer", "interaction": "advice"}, "tamer does not learn from advice"),
        ({"hyperparameters": {"a": {"alhpa": 0.1}}}, "hyperparameters:"),
        ({"episodes_per_run": 0}, "episodes_per_run"),
        (
            {"hyperparameters": {"a": {"alpha": float("nan")}}},
            "hyperparameters.a.alpha: must be a finite number, got nan",
        ),
        (
            {"hyperparameters": {"q": {"hidden": [150, float("inf")]}}},
            "hyperparameters.q.hidden[1]: must be a finite number, got inf",
        ),
    ],
)
def test_invalid_conditions_name_the_field(fields, says):
    with pytest.raises(ValidationError) as caught:
        condition(**fields)
    assert says in str(caught.value)


def test_a_final_form_needs_two_conditions():
    study = {"slug": "one", "name": "One", "questionnaires": {"final": "final_mountain_car"}}
    with pytest.raises(ValidationError, match="questionnaires.final: the final form compares"):
        StudySpec(**study, conditions=[condition()])
    both = StudySpec(**study, conditions=[condition(), condition(name="d")])
    assert both.questionnaires == {"final": "final_mountain_car"}


def test_balanced_latin_square_of_four_by_hand():
    assert balanced_latin_square(4) == [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]
    assert balanced_latin_square(2) == [[0, 1], [1, 0]]


@pytest.mark.parametrize("n", range(2, 7))
def test_every_condition_follows_every_other_equally_often(n):
    rows = balanced_latin_square(n)
    assert all(sorted(r) == list(range(n)) for r in rows)
    follows = {pair: 0 for pair in itertools.permutations(range(n), 2)}
    for row in rows:
        for a, b in itertools.pairwise(row):
            follows[(a, b)] += 1
    assert len(set(follows.values())) == 1
    positions = [[row.index(c) for row in rows] for c in range(n)]
    assert all(sorted(p) == sorted(positions[0]) for p in positions)


def test_flow_of_a_within_participants_study():
    kinds = [(p.kind, p.condition) for p in study_flow(2)]
    assert kinds == [
        ("consent", None),
        ("demographics", None),
        ("instructions", 0),
        ("training", 0),
        ("impression", 0),
        ("instructions", 1),
        ("training", 1),
        ("impression", 1),
        ("final", None),
        ("done", None),
    ]
