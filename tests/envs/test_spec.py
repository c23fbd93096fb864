"""Env references: any gymnasium env by id, its study defaults, the env_study table, the checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envs import EnvError, EnvSpec, make_env, resolve_env, study_info
from envs.discretise import action_grid
from envs.success import success_rule


def test_a_bare_gymnasium_id_runs_with_numbered_or_known_actions():
    spec = resolve_env("CartPole-v1")
    assert not spec.builtin
    study = spec.study
    assert [a.label["en"] for a in study.actions] == ["Push left", "Push right"]
    assert study.max_steps == 500 and study.success == "truncated"
    env = spec.make()
    check_env(env, skip_render_check=True)
    assert env.unwrapped.study is env.unwrapped.env_spec.study
    assert env.unwrapped.planned_overlay(0) is None
    env.reset(seed=0)
    assert env.render().shape == (400, 600, 3)


def test_a_discrete_space_without_names_gets_action_1_to_n_and_digit_keys():
    study = resolve_env("FrozenLake-v1").study
    assert [a.name for a in study.actions] == ["action_1", "action_2", "action_3", "action_4"]
    assert [a.label["de"] for a in study.actions][:2] == ["Aktion 1", "Aktion 2"]
    assert [a.keys for a in study.actions] == [("1",), ("2",), ("3",), ("4",)]


def test_ale_labels_come_from_the_action_meanings():
    study = resolve_env("ale_py:ALE/Pong-v5").study
    assert [a.name for a in study.actions] == [
        "noop", "fire", "right", "left", "rightfire", "leftfire",
    ]  # fmt: skip
    assert study.actions[4].label == {"en": "Right + Fire", "de": "Rechts + Feuer"}
    assert study.actions[2].keys == ("ArrowRight", "3")
    assert study.noop_action == 0


def test_minigrid_labels_success_and_flattened_observation():
    spec = resolve_env("minigrid:MiniGrid-DoorKey-5x5-v0")
    study = spec.study
    assert [a.name for a in study.actions] == [
        "left", "right", "forward", "pickup", "drop", "toggle", "done",
    ]  # fmt: skip
    assert study.actions[5].label["de"] == "Betätigen"
    assert study.success == "reward>0" and study.has_success
    env = spec.make()
    obs, info = env.reset(seed=1)
    # direction one-hot (4) and the 7x7x3 view; the mission text is dropped
    assert env.observation_space.shape == (151,) and obs.shape == (151,)
    assert obs[:4].sum() == 1 and info["success"] is False
    assert study.observation_high[4:7] == (10.0, 5.0, 2.0)


def test_env_study_overrides_every_field_and_round_trips_through_json():
    table = {
        "title": {"en": "Balance", "de": "Balancieren"},
        "names": ["l", "r"],
        "labels": {"en": ["Left"], "de": ["Links", "Rechts"]},
        "keys": ["a", ["d", "ArrowRight"]],
        "glyphs": ["<", ">"],
        "icons": ["arrow-left", "arrow-right"],
        "noop": ["r"],
        "step_wait_ms": 80,
        "step_wait_variants_ms": [40],
        "max_steps": 50,
        "interaction_limit": 10,
        "success": "return>=40",
        "veto": True,
        "feedback_keys": {"good": ["w"], "bad": "s"},
        "features": {"kind": "tiles", "tilings": 2, "tiles": 2, "low": [-1] * 4, "high": [1] * 4},
        "observation_low": [-5, -3, -1, -3],
        "observation_high": [5, 3, 1, 3],
    }
    spec = resolve_env("CartPole-v1", {"sutton_barto_reward": False}, table)
    study = spec.study
    assert study.title == {"en": "Balance", "de": "Balancieren"}
    assert [(a.name, a.label["en"], a.label["de"], a.keys) for a in study.actions] == [
        ("l", "Left", "Links", ("a",)),
        ("r", "Push right", "Rechts", ("d", "ArrowRight")),
    ]
    assert study.noop_action == 1 and study.veto and study.interaction_limit == 10
    assert (study.step_wait_ms, study.step_wait_variants_ms, study.max_steps) == (80, (40,), 50)
    assert study.feedback_keys == {"good": ("w",), "bad": ("s",)}
    again = EnvSpec.from_json(json.loads(json.dumps(spec.to_json())))
    assert again == spec and again.study == study
    env = spec.make()
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, info = env.step(steps % 2)
        steps, done = steps + 1, terminated or truncated
    assert steps <= 50 and info["success"] == (env.unwrapped.ret >= 40)


@pytest.mark.parametrize(
    ("env", "kwargs", "table", "message"),
    [
        ("CartPol-v1", None, None, r"^env: no environment 'CartPol-v1'.*'CartPole-v1'"),
        ("LabKit-Maze-v0", None, None, r"name the package first, e.g. 'minigrid:LabKit-Maze-v0'"),
        ("labkit_missing:Foo-v0", None, None, r"^env: .*package 'labkit_missing'.*install it"),
        ("CartPole-v1", {"poles": 2}, None, r"^env_kwargs: 'CartPole-v1' does not take"),
        ("CartPole-v1", None, {"keys": ["a", "a"]}, r"^env_study.keys: key 'a' is used by"),
        ("CartPole-v1", None, {"labels": {"en": ["a", "b", "c"]}}, r"^env_study.labels.en: 3"),
        ("CartPole-v1", None, {"discretize": 3}, r"^env_study.discretize: only a continuous"),
        ("mountain_car", None, {"discretize": 3}, r"^env_study.discretize: mountain_car's"),
        ("CartPole-v1", None, {"sucess": "terminated"}, r"did you mean 'success'"),
        ("CartPole-v1", None, {"success": "reward>>0"}, r"^env_study.success: unknown rule"),
        ("CartPole-v1", None, {"noop": ["stay"]}, r"^env_study.noop: no action 'stay'"),
        ("CartPole-v1", None, {"max_steps": 0}, r"^env_study.max_steps: expected an integer"),
        ("FrozenLake-v1", None, {"names": ["a", "a"]}, r"^env_study.names: name 'a' is used twice"),
        ("MountainCarContinuous-v0", None, {"discretize": 1}, r"at least 2 values"),
        ("MountainCarContinuous-v0", None, {"discretize_mode": "x"}, r"discretize_mode"),
    ],
)
def test_bad_references_are_refused_naming_the_field(env, kwargs, table, message):
    with pytest.raises(EnvError, match=message):
        resolve_env(env, kwargs, table)


def test_the_four_keep_their_classes_and_names():
    assert resolve_env("coachable/MountainCar-v0").env == "mountain_car"
    assert study_info("taxi").veto
    assert type(make_env("mountain_car")).__name__ == "MountainCar"
    relabelled = resolve_env("mountain_car", None, {"labels": {"en": ["L", "N", "R"]}})
    env = relabelled.make()
    assert env.study.actions[0].label["en"] == "L"
    assert study_info("mountain_car").actions[0].label["en"] == "Left"  # the class is untouched


def test_discretised_throttle_is_labelled_and_executes_its_value():
    spec = resolve_env("MountainCarContinuous-v0")
    study = spec.study
    assert [a.label["en"] for a in study.actions] == [
        "throttle \u22121.0",
        "throttle 0.0",
        "throttle +1.0",
    ]
    assert study.actions[2].label["de"] == "throttle +1,0"
    assert study.noop_action == 1
    assert spec.continuous_action(0) == [-1.0]
    env = spec.make()
    check_env(env, skip_render_check=True)
    env.reset(seed=0)
    assert env.unwrapped.executed(2).tolist() == [1.0]
    state = env.unwrapped.inner.unwrapped.state.copy()
    env.step(2)  # full throttle right speeds the car up to the right
    assert env.unwrapped.inner.unwrapped.state[1] > state[1]


def test_product_and_single_modes_over_two_dimensions():
    from gymnasium import spaces

    box = spaces.Box(np.array([-1.0, 0.0]), np.array([1.0, 2.0]))
    product = action_grid(box, 3, "product", ["steer", "gas"])
    assert product.n_actions == 9
    assert product.values[0] == (-1.0, 0.0) and product.values[-1] == (1.0, 2.0)
    assert product.label(5) == "steer 0.0, gas +2.0" and product.name(5) == "steer+0_gas+2"
    single = action_grid(box, 3, "single", ["steer", "gas"])
    assert single.values == ((0.0, 1.0), (-1.0, 1.0), (1.0, 1.0), (0.0, 0.0), (0.0, 2.0))
    assert action_grid(box, [2, 4], "product").n_actions == 8


@pytest.mark.parametrize(
    ("rule", "last_reward", "ret", "terminated", "truncated", "info", "success"),
    [
        ("terminated", 0.0, 0.0, True, False, {}, True),
        ("truncated", 0.0, 0.0, True, True, {}, False),
        ("reward>0", 0.9, 0.9, True, False, {}, True),
        ("reward > 0", 0.0, 0.0, True, False, {}, False),
        ("return>=195", 1.0, 195.0, False, True, {}, True),
        ("info.is_success", 0.0, 0.0, False, False, {"is_success": True}, True),
    ],
)
def test_success_rules(rule, last_reward, ret, terminated, truncated, info, success):
    assert success_rule(rule)(last_reward, ret, terminated, truncated, info) is success


def test_max_steps_beyond_the_registration_lifts_gymnasiums_time_limit():
    from envs.teachers.cartpole_policy import balance

    env = resolve_env("CartPole-v1", None, {"max_steps": 600}).make(render_mode=None)
    obs, _ = env.reset(seed=0)
    steps, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = env.step(balance(obs))
        steps, done = steps + 1, terminated or truncated
    assert (steps, info["success"]) == (600, True)  # not gymnasium's 500
