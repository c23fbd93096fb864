"""COACH: the actor's update by hand, its traces, and the policy-dependent teacher."""

import numpy as np
import pytest

from agents.learners.coach import Coach, log_policy_gradient, softmax
from agents.registry import make_agent, resolve_config
from envs import make_env
from envs.teachers import StepView, make_oracle
from envs.teachers.oracle_teacher import OracleTeacher
from envs.teachers.policy_dependent import PolicyDependentTeacher, advantage


def test_coach_update_by_hand():
    coach = Coach(2, 2, alpha=0.5, lam=0.5, sample=False)
    phi = np.array([1.0, 0.0])
    # pi is uniform at theta = 0: grad log pi(0 | s) is +0.5 phi in row 0 and -0.5 phi in row 1.
    np.testing.assert_allclose(
        log_policy_gradient(coach.model.theta, phi, 0), [[0.5, 0], [-0.5, 0]]
    )
    coach.update(+1.0, [(phi, 0, 1.0)])
    np.testing.assert_allclose(coach.model.theta, [[0.25, 0.0], [-0.25, 0.0]])
    assert coach.probabilities(phi)[0] == pytest.approx(softmax(np.array([0.25, -0.25]))[0])
    # One step without feedback halves the trace; the next feedback moves along what is left
    # plus its own credited gradient, weighted by the credit.
    coach.idle()
    np.testing.assert_allclose(coach.e, [[0.25, 0], [-0.25, 0]])
    before = coach.model.theta.copy()
    grad = log_policy_gradient(before, phi, 1)
    coach.update(-1.0, [(phi, 1, 0.5)])
    np.testing.assert_allclose(coach.model.theta, before - 0.5 * (coach.e))
    np.testing.assert_allclose(coach.e, [[0.25, 0], [-0.25, 0]] + 0.5 * grad)


def test_coach_samples_its_softmax_policy():
    coach = Coach(1, 2, seed=0)
    coach.model.theta[:] = [[np.log(3.0)], [0.0]]  # pi = (0.75, 0.25)
    picks = [int(np.argmax(coach.values(np.array([1.0])))) for _ in range(4000)]
    assert np.mean(np.array(picks) == 0) == pytest.approx(0.75, abs=0.03)


def test_coach_is_a_registry_configuration():
    cfg = resolve_config("coach", "mountain_car")
    assert cfg["f"]["kind"] == "coach" and cfg["credit"]["rule"] == "last_k"
    agent = make_agent("coach", "gridworld", {"f": {"alpha": 0.2}}, seed=0)
    assert agent.learns_from == ("feedback",) and not agent.uses_reward
    restored = type(agent).load(agent.save())
    assert restored.channels["f"].learner.alpha == 0.2


def test_policy_dependent_feedback_fades_when_the_agent_does_the_good_thing():
    env = make_env("mountain_car")
    oracle = make_oracle("mountain_car")
    state = np.array([-0.5, 0.01])  # moving right: right (2) is good
    on_good = np.array([0.0, 0.0, 1.0])
    assert advantage(oracle, env, state, 2, on_good) == 0.0
    assert advantage(oracle, env, state, 0, on_good) == -2.0
    assert advantage(oracle, env, state, 2, np.full(3, 1 / 3)) == pytest.approx(4 / 3)
    inner = OracleTeacher(oracle, ("feedback",), probability=1.0, seed=0)
    teacher = PolicyDependentTeacher(inner, oracle, policy=lambda s: on_good, seed=0)
    teacher.begin_run(0)
    good = [teacher.react(env, StepView(0, state, 2, 0.0)) for _ in range(50)]
    bad = [teacher.react(env, StepView(0, state, 0, 0.0)) for _ in range(50)]
    assert all(events == [] for events in good)
    assert all(len(events) == 1 and events[0].value == -1 for events in bad)
