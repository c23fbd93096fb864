"""Study files with preference queries and COACH: the kinds, the query settings, the algorithms."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from server.studies.spec import ConditionSpec, interaction_kinds


def condition(**fields):
    base = {"name": "c", "env": "mountain_car", "algorithm": "preference"}
    return ConditionSpec(**{**base, **fields})


def test_a_preference_condition_stores_its_query_settings_with_the_algorithm():
    spec = condition(interaction="preference", preferences={"every": 2, "budget": 10})
    resolved = spec.resolved()
    assert resolved["interaction"] == "preference"
    assert resolved["hyperparameters"]["preferences"] == {"every": 2, "budget": 10}
    assert interaction_kinds(resolved["interaction"]) == ("preference",)


def test_a_combination_is_stored_as_its_kinds():
    spec = condition(algorithm="preference_tamer", kinds=["feedback", "preference"])
    assert spec.resolved()["interaction"] == "feedback+preference"
    assert interaction_kinds("feedback+preference") == ("feedback", "preference")
    assert condition(algorithm="advice", kinds=["advice"]).resolved()["interaction"] == "advice"


@pytest.mark.parametrize("algorithm", ["coach", "preference", "sim_preference"])
def test_the_new_algorithms_are_conditions(algorithm):
    interaction = "feedback" if algorithm == "coach" else "preference"
    assert condition(algorithm=algorithm, interaction=interaction).resolved()["algorithm"]


@pytest.mark.parametrize(
    ("fields", "says"),
    [
        ({"interaction": "preference", "preferences": {"every": 0}}, "preferences.every"),
        ({"interaction": "preference", "preferences": {"evry": 2}}, "did you mean 'every'"),
        ({"interaction": "preference", "preferences": {"when": "later"}}, "preferences.when"),
        ({"algorithm": "tamer", "interaction": "preference"}, "tamer does not learn from pref"),
        ({"algorithm": "coach", "interaction": "feedback", "preferences": {}}, "preferences:"),
        ({}, "interaction: give either interaction"),
        ({"interaction": "preference", "kinds": ["preference"]}, "give either"),
        ({"kinds": ["preference", "preference"]}, "kinds: each kind once"),
        ({"kinds": ["feedback", "preference"]}, "preference does not learn from feedback"),
    ],
)
def test_bad_preference_settings_name_the_field(fields, says):
    with pytest.raises(ValidationError, match=says):
        condition(**fields)


def test_the_preference_template_validates_and_round_trips():
    from server.admin.design import spec_from_toml, spec_to_toml, templates

    spec = spec_from_toml(templates()["mountain-car-preferences"])
    kinds = [c.kind_list() for c in spec.conditions]
    assert kinds == [("preference",), ("feedback",), ("feedback", "preference")]
    assert spec.conditions[0].resolved()["hyperparameters"]["preferences"]["budget"] == 14
    assert spec_from_toml(spec_to_toml(spec)) == spec
