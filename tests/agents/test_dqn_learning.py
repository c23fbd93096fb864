"""Double DQN learns a control task from its reward: CartPole-v1 in a few thousand steps."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.evaluation import greedy_returns
from agents.learners.dqn import DoubleDQN


@pytest.fixture(autouse=True)
def one_torch_thread():
    """One intra-op thread: fastest for networks this small, and immune to a busy machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_cartpole_balances_after_6000_steps():
    # Epsilon 1 -> 0.05 over the first 3000 steps. An untrained greedy network pushes one way
    # and drops the pole in about 10 steps, a random policy in about 22; trained, it balances
    # for 166 steps on average (150-215 with seeds 1-3), the episode limit being 500.
    steps = 6000
    env = gym.make("CartPole-v1")
    dqn = DoubleDQN(
        4,
        2,
        lr=1e-3,
        batch_size=64,
        memory_size=10_000,
        target_update=250,
        learning_starts=500,
        hidden=(64, 64),
        loss="huber",
        max_grad_norm=10.0,
        seed=0,
    )
    untrained = np.mean(greedy_returns(dqn, env, 5, seed=100))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for step in range(steps):
        eps = max(0.05, 1.0 - step / (steps / 2))
        explore = rng.random() < eps
        action = int(rng.integers(2)) if explore else int(np.argmax(dqn.values(obs)))
        obs_next, reward, terminated, truncated, _ = env.step(action)
        dqn.update(obs, action, float(reward), obs_next, None, terminated)
        obs = env.reset()[0] if terminated or truncated else obs_next
    trained = np.mean(greedy_returns(dqn, env, 10, seed=100))
    assert untrained < 30
    assert trained >= 100, trained
    env.close()
