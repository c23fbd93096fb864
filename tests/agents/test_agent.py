"""The fusion agent: the contract, save/restore, advice gates, and short learning runs."""

import numpy as np
import pytest

from agents.episode import Episode, run_episode
from agents.evaluation import evaluate
from agents.registry import ALGORITHMS, make_agent, resolve_config
from envs import make_env
from envs.teachers import make_oracle
from envs.teachers.oracle_teacher import make_teacher

LINEAR = [a for a in ALGORITHMS if a not in ("dqn", "deep_tamer", "deep_advice")]
APPLIES = {
    "gridworld": LINEAR,
    "taxi": LINEAR,
    "mountain_car": LINEAR,
    "lunar_lander": [
        "dqn",
        "deep_tamer",
        "deep_advice",
        "sim_tamer",
        "sim_advice",
        "sim",
        "advised_tamer",
        "supervised_advice",
        "srl",
    ],
}


def train(env_name, algorithm, episodes, seed=0, overrides=None, step_wait=None, human=None):
    """Teach ``algorithm`` on ``env_name`` with its oracle; returns agent, env and returns."""
    env = make_env(env_name)
    agent = make_agent(algorithm, env, overrides, seed=seed, episodes=episodes)
    kinds = ALGORITHMS[algorithm].kinds
    teacher = make_teacher(make_oracle(env_name), kinds, human=human, seed=seed)
    teacher.begin_run(seed)
    wait = step_wait or env.study.step_wait_ms / 1000
    returns = []
    for i in range(episodes):
        teacher.begin_episode(i)
        episode = Episode(env, agent, kinds=kinds)
        run_episode(episode, teacher, wait, seed=seed * 1000 + i)
        returns.append(episode.ret)
    return agent, env, returns


@pytest.mark.parametrize(
    ("env_name", "algorithm"),
    [(e, a) for e, algos in APPLIES.items() for a in algos],
)
def test_every_algorithm_runs_on_every_env_it_applies_to(env_name, algorithm):
    episodes = 1 if env_name == "lunar_lander" else 2
    agent, env, returns = train(env_name, algorithm, episodes)
    assert len(returns) == episodes and all(np.isfinite(returns))
    assert agent.episodes == episodes
    result = evaluate(agent, env, episodes=1)
    assert len(result.returns) == 1


@pytest.mark.parametrize(
    "algorithm", ["sarsa", "tamer", "advice", "sim", "srl", "supervised_advice", "advised_tamer"]
)
def test_save_restore_gives_identical_decisions_and_updates(algorithm):
    agent, env, _ = train("mountain_car", algorithm, 2)
    twin = type(agent).load(agent.save())
    kinds = ALGORITHMS[algorithm].kinds
    runs = []
    for a in (agent, twin):
        teacher = make_teacher(make_oracle("mountain_car"), kinds, seed=7)
        teacher.begin_run(7)
        teacher.begin_episode(0)
        episode = Episode(env, a, kinds=kinds)
        run_episode(episode, teacher, 0.068, seed=99)
        runs.append([s.executed for s in episode.steps])
    assert runs[0] == runs[1]
    for name, ch in agent.channels.items():
        phi = ch.features(np.array([-0.5, 0.01]))
        np.testing.assert_array_equal(
            ch.learner.values(phi), twin.channels[name].learner.values(phi)
        )


def test_deep_agent_save_restore_is_exact():
    agent, env, _ = train("lunar_lander", "sim_advice", 1)
    twin = type(agent).load(agent.save())
    actions = []
    for a in (agent, twin):
        teacher = make_teacher(make_oracle("lunar_lander"), ("advice",), seed=3)
        teacher.begin_run(3)
        teacher.begin_episode(0)
        episode = Episode(env, a, kinds=("advice",))
        run_episode(episode, teacher, 0.063, seed=5)
        actions.append([s.executed for s in episode.steps])
    assert actions[0] == actions[1]


def test_srl_follows_advice_for_the_current_state_at_once():
    env = make_env("mountain_car")
    agent = make_agent("srl", env, seed=0)
    state, _ = env.reset(seed=0)
    planned = agent.begin_episode(state)
    advised = (planned + 1) % 3
    assert agent.advice(advised, t=0.01) == advised
    assert agent.planned == advised
    # The advice is used once: the next state falls back to the Q model.
    next_state, r, term, trunc, _ = env.step(advised)
    agent.step(r, next_state, term, trunc, 0.068)
    assert agent.weights() == {"a": 0.0, "q": 1.0}


def test_supervised_advice_switches_between_a_s_and_a_a():
    env = make_env("mountain_car")
    agent = make_agent("supervised_advice", env, {"a": {"alpha": 0.0}}, seed=0)
    state, _ = env.reset(seed=0)
    agent.begin_episode(state)
    assert agent.weights() == {"a_s": 0.0, "a": 1.0}
    # With alpha 0 the learned A_A cannot prefer the advice: following it is A_S's doing.
    learned_choice = agent.planned
    advised = (learned_choice + 1) % 3
    assert agent.advice(advised, t=0.0) == advised
    assert agent.weights() == {"a_s": 1.0, "a": 0.0}
    next_state, r, term, trunc, _ = env.step(advised)
    agent.step(r, next_state, term, trunc, 0.068)
    assert agent.weights() == {"a_s": 0.0, "a": 1.0}


def test_advice_for_a_past_state_learns_without_replanning():
    env = make_env("mountain_car")
    agent = make_agent("advice", env, seed=0)
    s0, _ = env.reset(seed=0)
    agent.begin_episode(s0)
    s1, r, term, trunc, _ = env.step(agent.planned)
    planned = agent.step(r, s1, term, trunc, 0.068)
    before = agent.channels["a"].learner.values(agent.channels["a"].features(s0)).copy()
    assert agent.advice(0, t=0.1, state=s0) == planned
    after = agent.channels["a"].learner.values(agent.channels["a"].features(s0))
    assert after[0] > before[0]


def test_veto_replans_and_counts_as_bad_feedback():
    env = make_env("taxi")
    agent = make_agent("tamer", env, seed=0)
    state, _ = env.reset(seed=0)
    vetoed = agent.begin_episode(state)
    phi = agent.channels["f"].features(state)
    before = agent.channels["f"].learner.values(phi)[vetoed]
    new = agent.veto(t=0.5)
    assert new != vetoed
    assert agent.channels["f"].learner.values(phi)[vetoed] < before


def test_frozen_copy_neither_learns_nor_changes_the_agent():
    agent, env, _ = train("mountain_car", "sim_advice", 2)
    before = agent.save()
    evaluate(agent, env, episodes=2, model="q")
    evaluate(agent, env, episodes=2, model="fused")
    assert agent.save() == before
    with pytest.raises(ValueError, match="no reward model"):
        make_agent("tamer", env).frozen(model="q")


def test_resolve_config_layers_the_thesis_settings():
    cfg = resolve_config("sim_tamer", "mountain_car")
    assert cfg["q"]["init"] == -120.0 and cfg["q"]["alpha"] == 0.01
    assert cfg["f"]["alpha"] == 0.05 and cfg["credit"] == {
        "rule": "last_k",
        "k": 5,
        "min_react": 0.2,
        "max_react": 0.9,
    }
    assert cfg["weights"]["lambda_sim"] == 0.9 and cfg["weights"]["a"] == 0.7
    assert resolve_config("srl", "gridworld")["q"]["init"] == -50.0
    assert resolve_config("sim_advice", "mountain_car", {"fusion": "cs"})["fusion"] == "cs"


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"q": {"alpah": 0.1}}, "alpah"),
        ({"fusion": "cs"}, "does not use fusion"),
        ({"f": {"alpha": 0.1}}, "has no 'f' model"),
        ({"polcy": {}}, "polcy"),
    ],
)
def test_typos_in_settings_are_named(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_agent("sarsa", "mountain_car", overrides)


def test_unknown_algorithm_lists_the_known_ones():
    with pytest.raises(ValueError, match="sim_advice"):
        make_agent("sim_advise", "mountain_car")


def test_same_seed_same_run():
    runs = [train("gridworld", "advice", 3, seed=4)[2] for _ in range(2)]
    assert runs[0] == runs[1]


# -- short learning runs with the oracle teachers ---------------------------------------------


@pytest.mark.parametrize("algorithm", ["advice", "tamer"])
def test_gridworld_oracle_teaching_reaches_the_chest(algorithm):
    agent, env, returns = train("gridworld", algorithm, 30)
    result = evaluate(agent, env, episodes=25)
    chest = [r for r in result.returns if r > 10]  # only the chest pays more than 10
    assert len(chest) >= 20, result.returns


def test_mountain_car_advice_reaches_the_flag_within_a_few_episodes():
    agent, env, returns = train("mountain_car", "advice", 8)
    assert max(returns[:8]) > -200
    assert evaluate(agent, env, episodes=10).success_rate >= 0.8


def test_sarsa_improves_on_mountain_car():
    _, _, returns = train("mountain_car", "sarsa", 120, overrides={"q": {"alpha": 0.05}})
    assert np.mean(returns[-20:]) > np.mean(returns[:20]) + 20
