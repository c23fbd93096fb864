"""Preference comparisons: Bradley–Terry learning, query selection, the query source, Q from r̂."""

import numpy as np
import pytest

from agents.episode import Episode, run_episode
from agents.preferences import Answer, Clip, Comparison, Query
from agents.preferences.learner import preference_learner
from agents.preferences.queries import QuerySource
from agents.preferences.reward_model import RewardEnsemble, bradley_terry
from agents.preferences.selection import select_pair
from agents.registry import make_agent, resolve_config
from envs import make_env


def clip(phis, actions, episode=0, first=0):
    phis = np.asarray(phis, float)
    n = len(actions)
    return Clip(
        episode, first, first + n - 1, phis, np.asarray(actions), np.zeros(n), (None,) * (n + 1)
    )


def linear_task(rng, n_features=6, n_actions=2, steps=10):
    """A task whose true reward is linear in the features: r(s, a) = w_a . phi(s)."""
    w = rng.normal(size=(n_actions, n_features))

    def random_clip(i):
        return clip(rng.normal(size=(steps, n_features)), rng.integers(n_actions, size=steps), i)

    def true_return(c):
        return float(sum(w[a] @ p for p, a in zip(c.phis, c.actions, strict=True)))

    return w, random_clip, true_return


def test_r_hat_recovers_a_linear_reward_from_oracle_answers():
    """The reference check: correlation >= 0.95 with the true reward after 200 answers."""
    seed = int(np.random.SeedSequence().entropy % 2**31)
    print("seed", seed)
    rng = np.random.default_rng(seed)
    w, random_clip, true_return = linear_task(rng)
    model = RewardEnsemble(6, 2, seed=seed, epochs=100, batch_size=200, l2=1e-4, lr=0.05)
    for i in range(200):
        left, right = random_clip(2 * i), random_clip(2 * i + 1)
        better = Answer.LEFT if true_return(left) > true_return(right) else Answer.RIGHT
        assert model.add(Comparison(Query(i, left, right), better))
    model.train()
    phis = rng.normal(size=(500, 6))
    actions = rng.integers(2, size=500)
    true = np.einsum("ij,ij->i", w[actions], phis)
    assert np.corrcoef(model.predict(phis, actions), true)[0, 1] >= 0.95


def test_bradley_terry_targets_equal_and_cant_tell():
    a = clip([[1.0], [1.0]], [0, 0])
    b = clip([[0.0], [0.0]], [0, 0], first=5)
    assert bradley_terry(np.array(2.0), np.array(0.0)) == pytest.approx(1 / (1 + np.exp(-2)))
    assert [x.target for x in Answer] == [1.0, 0.0, 0.5, None]
    model = RewardEnsemble(1, 1, seed=0, epochs=100, lr=0.05, l2=0.0)
    assert not model.add(Comparison(Query(0, a, b), Answer.CANT_TELL))
    assert model.comparisons == []
    # "Equally good" many times over: the clips' predicted returns become equal.
    for i in range(10):
        model.add(Comparison(Query(i, a, b), Answer.EQUAL))
    model.train()
    p = model.preference_probabilities(Query(0, a, b))
    assert np.all(np.abs(p - 0.5) < 0.05)
    with pytest.raises(ValueError, match="answer must be one of left, right, equal, cant_tell"):
        Answer.parse("maybe")


def test_disagreement_selects_the_pair_the_members_disagree_on():
    import torch

    model = RewardEnsemble(2, 1, kind="linear", seed=0)
    with torch.no_grad():
        for m, net in enumerate(model.nets):
            net.layers[0].weight[:] = torch.tensor([[1.0, (m - 1) * 3.0]])
            net.layers[0].bias.zero_()
    agreed = (clip([[1.0, 0.0]], [0]), clip([[0.0, 0.0]], [0], first=1))
    disputed = (clip([[0.0, 1.0]], [0], first=2), clip([[0.0, 0.0]], [0], first=3))
    assert select_pair([agreed, disputed], model, "disagreement") is disputed
    assert select_pair([disputed, agreed], model, "disagreement") is disputed
    assert select_pair([agreed, disputed], model, "random") is agreed


def run_with_source(algorithm="preference", overrides=None, episodes=4):
    env = make_env("gridworld")
    agent = make_agent(algorithm, env, overrides, seed=3, episodes=episodes)
    source = QuerySource.for_agent(agent, seed=3)
    for i in range(episodes):
        episode = Episode(env, agent, kinds=())
        run_episode(episode, None, step_wait=0.5, seed=i)
        source.record(i, episode)
    return agent, source


def test_query_source_asks_every_k_within_the_budget():
    prefs = {"every": 2, "budget": 3, "queries": 2, "clip_steps": 5}
    agent, source = run_with_source(overrides={"preferences": prefs})
    assert [source.due(i) for i in range(4)] == [False, True, False, True]
    first = source.next_queries()
    assert len(first) == 2 and all(q.left.steps == 5 for q in first)
    assert len(source.next_queries()) == 1 and not source.due(3)
    assert source.next_queries() == []
    source.answer(first[0].id, "cant_tell")
    source.answer(first[1].id, Answer.LEFT)
    assert len(source.log.answered) == 2 and len(agent.channels["q"].learner.model.comparisons) == 1
    with pytest.raises(ValueError, match="not waiting"):
        source.answer(first[1].id, "left")
    assert source.needs_update and np.isfinite(source.update()) and not source.needs_update


def test_q_learns_from_r_hat_and_the_checkpoint_keeps_it():
    agent, source = run_with_source()
    learner = preference_learner(agent)
    for _ in range(5):
        (query,) = source.next_queries()
        source.answer(query.id, "left")
    source.update()
    phi = learner.reward_features(np.array([4, 8]))
    z = learner.model.normalised(phi, 1)
    assert learner.learned_reward(phi, 1, reward=-1.0) == pytest.approx(z - 1.0)
    restored = type(agent).load(agent.save())
    twin = preference_learner(restored)
    assert twin.model.normalised(phi, 1) == pytest.approx(z)
    assert len(twin.model.comparisons) == 5
    added = preference_learner(make_agent("sim_preference", "gridworld", seed=0))
    assert added.learned_reward(phi, 1, reward=-1.0) == -1.0  # no answers yet: r̂ counts 0


def test_registry_configs_of_the_preference_algorithms():
    cfg = resolve_config("preference", "mountain_car", {"preferences": {"budget": 10}})
    assert cfg["preferences"]["reward"] == "replace" and cfg["preferences"]["budget"] == 10
    assert cfg["q"]["kind"] == "sarsa"
    assert resolve_config("sim_preference", "gridworld")["preferences"]["reward"] == "add"
    assert resolve_config("preference", "lunar_lander")["q"]["kind"] == "dqn"
    with pytest.raises(ValueError, match="tamer asks no preferences"):
        resolve_config("tamer", "gridworld", {"preferences": {}})
    with pytest.raises(ValueError, match="unknown setting 'budgt' \\(did you mean 'budget'"):
        make_agent("preference", "gridworld", {"preferences": {"budgt": 3}})
    with pytest.raises(ValueError, match="preferences.selection: expected"):
        make_agent("preference", "gridworld", {"preferences": {"selection": "best"}})


def test_the_deep_reward_model_learns_the_answers_too():
    seed = int(np.random.SeedSequence().entropy % 2**31)
    print("seed", seed)
    rng = np.random.default_rng(seed)
    w, random_clip, true_return = linear_task(rng, n_features=3, n_actions=2, steps=5)
    model = RewardEnsemble(3, 2, kind="deep", hidden=(16,), seed=seed, epochs=40, lr=0.02)
    held_out = [(random_clip(1000 + i), random_clip(2000 + i)) for i in range(100)]
    for i in range(100):
        left, right = random_clip(2 * i), random_clip(2 * i + 1)
        better = Answer.LEFT if true_return(left) > true_return(right) else Answer.RIGHT
        model.add(Comparison(Query(i, left, right), better))
    model.train()
    agree = [
        (model.preference_probabilities(Query(0, a, b)).mean() > 0.5)
        == (true_return(a) > true_return(b))
        for a, b in held_out
    ]
    # Comparisons of the true linear reward are learnable: well above chance on new pairs.
    assert np.mean(agree) >= 0.8
