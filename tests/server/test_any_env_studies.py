"""Study files that name gymnasium envs: the shipped templates, refusals that name the field,
the condition's env reference through the database, the worker's run and the Minari export."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from envs import make_env, resolve_env
from server.admin.design import SpecError, spec_from_toml, spec_to_toml, templates
from server.admin.replay import RecordedStep, re_execute
from server.db.models import Condition, Episode, Step, TrainingRun
from server.export.minari import ConditionTrajectories, env_description, trajectory, write_minari
from server.live.agent_host import AgentHost, stored_observation
from server.live.condition import LiveCondition, run_env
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


def played(env: Any, seed: int, steps: int) -> list[Step]:
    """``steps`` random steps of ``env`` from ``reset(seed)``, as the live session stores them."""
    state, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    rows = []
    for k in range(steps):
        action = int(env.action_space.sample())
        after, reward, terminated, truncated, _ = env.step(action)
        rows.append(
            Step(
                index=k,
                observation=stored_observation(state),
                executed=action,
                reward=float(reward),
                terminated=terminated,
                truncated=truncated,
            )
        )
        state = after
    return rows


def test_the_minari_export_holds_a_discretised_env_and_recovers_pictures(tmp_path, monkeypatch):
    seed = int(np.random.default_rng().integers(1000))
    print("seed", seed)
    episode = Episode(id=1, seed=seed, number=1, index=0, outcome="reset", counted=True, ret=0.0)
    run = TrainingRun(id=1, number=1)
    throttle = resolve_env("MountainCarContinuous-v0", None, {"discretize": 3})
    env = make_env(throttle)
    steps = played(env, seed, 12)
    found = trajectory(env, episode, steps, "ABC", run)
    # The stored states and the final one the replay reached, as the learners saw them.
    assert found.observations.shape == (13, 2)
    assert found.metadata["final_observation"] == "replayed"
    assert found.actions.tolist() == [s.executed for s in steps]
    data = ConditionTrajectories(
        dataset_id="coachable/throttle-advice-v0",
        env_id=throttle.env,
        env=throttle.name,
        algorithm="advice",
        description="throttle" + env_description(throttle),
        episodes=[found],
        spaces=(env.observation_space, env.action_space),
    )
    assert "2 = [1.0]" in data.description
    write_minari(tmp_path, [data])
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset("coachable/throttle-advice-v0")
    (stored,) = list(dataset.iterate_episodes())
    assert stored.actions.tolist() == [s.executed for s in steps]
    np.testing.assert_allclose(stored.observations, found.observations)

    # Pong's screens are stored as []: the export re-executes the episode for them.
    pong = make_env(resolve_env("ale_py:ALE/Pong-v5", {"repeat_action_probability": 0.0}))
    screens = played(pong, seed, 5)
    assert all(s.observation == [] for s in screens)
    found = trajectory(pong, episode, screens, "ABC", run)
    assert found.observations.shape == (6, 210, 160, 3)
    assert found.metadata["observations"] == "re-executed"
    pong.reset(seed=seed)
    np.testing.assert_array_equal(found.observations[1], pong.step(screens[0].executed)[0])


def test_a_replay_says_plainly_when_a_gymnasium_env_does_not_retrace_its_episode():
    reference = resolve_env("CartPole-v1")
    env = run_env(reference, familiarization=False)
    steps = played(env, 3, 6)
    recorded = tuple(
        RecordedStep(s.index, tuple(s.observation), 0, s.executed, s.reward, False, False, 0, 0, 0)
        for s in steps
    )
    assert re_execute(run_env(reference, False), 3, recorded) is None  # it does retrace
    # As an env would that draws on its own randomness: the stored step 4 is not reached again.
    changed = (*recorded[:4], replace(recorded[4], observation=(9.0, 9.0, 9.0, 9.0)), recorded[5])
    divergence = re_execute(run_env(reference, False), 3, changed)
    assert divergence.step == 4
    assert "CartPole-v1 does not retrace an episode from its seed and actions" in divergence.reason
