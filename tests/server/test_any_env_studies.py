"""Study files that name gymnasium envs: the shipped templates, refusals that name the field,
the condition's env reference through the database, the worker's run and the Minari export."""

from __future__ import annotations

import numpy as np
import pytest

from server.admin.design import SpecError, spec_from_toml, spec_to_toml, templates
from server.db.models import Condition
from server.live.agent_host import AgentHost
from server.live.condition import LiveCondition
from server.live.worker_api import RunSpec
from server.studies.service import condition_env, describe_condition
from server.studies.spec import ConditionSpec


def condition(**fields):
    base = {"name": "c", "algorithm": "advice", "interaction": "advice"}
    return ConditionSpec(**{**base, **fields})


@pytest.mark.parametrize("slug", ["minigrid-doorkey", "mountain-car-continuous"])
def test_the_gymnasium_templates_validate_and_round_trip(slug):
    spec = spec_from_toml(templates()[slug])
    assert spec_from_toml(spec_to_toml(spec)) == spec
    for c in spec.conditions:
        assert c.env_spec.study.actions  # labels and keys from the env or the file


@pytest.mark.slow  # the deep learners' network on Pong's screen takes a while to build
def test_the_pong_template_validates():
    (deep,) = spec_from_toml(templates()["pong-deep-tamer"]).conditions
    assert deep.env_spec.study.actions[0].name == "noop"


@pytest.mark.parametrize(
    ("fields", "says"),
    [
        ({"env": "CartPol-v1"}, "env: no environment 'CartPol-v1'"),
        ({"env": "no_such_lab_package:Maze-v0"}, "env: 'no_such_lab_package:Maze-v0' needs"),
        ({"env": "CartPole-v1", "env_kwargs": {"gravity": 3}}, "env_kwargs:"),
        ({"env": "CartPole-v1", "env_study": {"discretize": 3}}, "env_study.discretize:"),
        ({"env": "CartPole-v1", "env_study": {"keys": ["a", "a"]}}, "env_study.keys:"),
        ({"env": "CartPole-v1", "env_study": {"speed": 2}}, "env_study.speed: unknown field"),
        (
            {"env": "CartPole-v1", "env_study": {"labels": {"en": ["a", "b", "c"]}}},
            "env_study.labels",
        ),
    ],
)
def test_a_bad_env_reference_is_refused_with_its_field_named(fields, says):
    with pytest.raises(ValueError, match="validation error") as caught:
        condition(**fields)
    assert says in str(caught.value)


def test_a_study_file_with_a_bad_env_names_the_condition_and_the_field():
    text = templates()["mountain-car-continuous"].replace("discretize = 3", "discretize = 1")
    with pytest.raises(SpecError) as caught:
        spec_from_toml(text)
    assert "conditions[0]" in str(caught.value) and "env_study.discretize" in str(caught.value)


def test_a_stored_condition_keeps_its_env_reference_and_a_worker_runs_it():
    spec = condition(
        env="MountainCarContinuous-v0",
        env_study={"discretize": 3, "dimensions": ["throttle"], "step_wait_ms": 50},
    )
    row = Condition(id=1, position=0, **spec.resolved())
    assert row.step_wait_ms == 50 and row.env_study["discretize"] == 3
    reference = condition_env(row)
    assert reference == spec.env_spec
    assert describe_condition(row)["env_study"] == spec.env_study
    # The worker's side: a run of the condition steps the continuous env through its three
    # actions, and what it stores is the learners' observation (position, velocity).
    live = LiveCondition.of(reference, "advice", "advice")
    host = AgentHost(RunSpec(live, seed=5))
    frame = host.start(seed=5, t=0.0, t_show=0.0)
    assert frame.overlay is None and frame.png.startswith(b"\x89PNG")
    assert len(frame.observation) == 2
    advanced = host.advance([], t=0.05, t_show=0.05)
    assert advanced.step.executed in (0, 1, 2) and len(advanced.step.observation) == 2
    value = reference.continuous_action(advanced.step.executed)
    assert value == [(-1.0, 0.0, 1.0)[advanced.step.executed]]
    assert np.isfinite(advanced.step.reward)
