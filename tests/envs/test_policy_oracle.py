"""Policy oracles: a callable, a saved Coachable agent, an SB3 model, another env's oracle."""

from __future__ import annotations

import numpy as np
import pytest

from agents.checkpoint import save_agent
from agents.episode import Episode, run_episode
from agents.registry import make_agent
from envs import resolve_env
from envs.teachers import make_oracle
from envs.teachers.base import StepView
from envs.teachers.cartpole_policy import balance
from envs.teachers.human_like import HumanLikeTeacher
from envs.teachers.oracle_teacher import make_teacher
from envs.teachers.policy_oracle import PolicyOracle


def test_the_cartpole_controller_balances_the_pole_for_the_whole_episode():
    env = resolve_env("CartPole-v1").make(render_mode=None)
    for seed in (0, 1, 2):
        obs, _ = env.reset(seed=seed)
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(balance(obs))
            steps += 1
        assert (steps, terminated, info["success"]) == (500, False, True)


def test_a_callable_advises_and_judges_the_planned_action():
    oracle = make_oracle("envs.teachers.cartpole_policy:balance")
    env = resolve_env("CartPole-v1").make(render_mode=None)
    leaning_right = np.array([0.0, 0.0, 0.1, 0.5])
    assert oracle.advice(env, leaning_right) == 1
    assert oracle.feedback(env, leaning_right, 1) == 1
    assert oracle.feedback(env, leaning_right, 0) == -1


def test_the_mountain_car_oracle_teaches_the_discretised_continuous_car():
    spec = resolve_env("MountainCarContinuous-v0")
    env = spec.make(render_mode=None)
    oracle = make_oracle("mountain_car", actions=[[-1.0], [0.0], [1.0]])
    moving_left, moving_right = np.array([-0.5, -0.01]), np.array([-0.5, 0.01])
    assert spec.continuous_action(oracle.advice(env, moving_left)) == [-1.0]
    assert spec.continuous_action(oracle.advice(env, moving_right)) == [1.0]
    # with five throttles the oracle's right (+1) is still the nearest, the last one
    five = resolve_env("MountainCarContinuous-v0", None, {"discretize": 5}).make(render_mode=None)
    assert oracle.advice(five, moving_right) == 4


def test_a_continuous_policy_is_mapped_to_the_nearest_discretised_action():
    env = resolve_env("MountainCarContinuous-v0", None, {"discretize": 5}).make(render_mode=None)
    oracle = PolicyOracle(lambda obs: np.array([0.4], dtype=np.float32))
    assert oracle.advice(env, np.zeros(2)) == 3  # throttle +0.5


def test_a_saved_coachable_agent_advises_its_greedy_choice(tmp_path):
    env = resolve_env("CartPole-v1").make(render_mode=None)
    agent = make_agent("advice", env, seed=3)
    teacher = make_teacher(make_oracle("envs.teachers.cartpole_policy:balance"), ["advice"], 1.0)
    teacher.begin_run(0)
    for i in range(3):
        run_episode(Episode(env, agent, kinds=("advice",)), teacher, 0.05, seed=i)
    path = tmp_path / "advice.zip"
    path.write_bytes(save_agent(agent))
    oracle = make_oracle(str(path))
    greedy = agent.frozen(seed=0)
    for seed in range(5):
        state, _ = env.reset(seed=seed)
        assert oracle.advice(env, state) == greedy.begin_episode(state)


def test_a_stable_baselines3_model_file_advises_its_prediction(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    # An untrained network predicts deterministically too; training adds nothing to the check.
    model = sb3.DQN("MlpPolicy", "CartPole-v1", seed=0, device="cpu")
    model.save(tmp_path / "dqn")
    oracle = make_oracle(str(tmp_path / "dqn.zip"))
    env = resolve_env("CartPole-v1").make(render_mode=None)
    for seed in range(5):
        state, _ = env.reset(seed=seed)
        predicted = int(model.predict(state, deterministic=True)[0])
        assert oracle.advice(env, state) == predicted
        assert oracle.feedback(env, state, predicted) == 1


def test_the_human_like_teacher_wraps_a_policy_oracle():
    oracle = make_oracle("envs.teachers.cartpole_policy:balance")
    teacher = make_teacher(oracle, ["feedback", "advice"], 1.0, human={"error": 0.0}, draw="kind")
    assert isinstance(teacher, HumanLikeTeacher)
    teacher.begin_run(1)
    teacher.begin_episode(0)
    env = resolve_env("CartPole-v1").make(render_mode=None)
    state, _ = env.reset(seed=0)
    events = teacher.react(env, StepView(0, state, planned_action=1 - balance(state), time=1.0))
    assert {e.kind for e in events} == {"feedback", "advice"}
    assert all(e.time >= 1.2 for e in events)  # a human's delay, 0.2 to 0.9 s
    assert next(e for e in events if e.kind == "advice").action == balance(state)
    assert next(e for e in events if e.kind == "feedback").value == -1


@pytest.mark.parametrize(
    ("source", "message"),
    [
        ("envs.teachers.cartpole_policy:nothing", "has no 'nothing'"),
        ("labkit_missing.policies:act", "cannot import 'labkit_missing.policies'"),
        ("missing.zip", "no model file 'missing.zip'"),
        ("CartPole-v1", "no oracle for environment 'CartPole-v1'"),
    ],
)
def test_bad_oracles_are_refused(source, message):
    with pytest.raises(ValueError, match=message):
        make_oracle(source)
