"""Our Double DQN's gradient step is stable-baselines3's DQN step (with the ``bench`` extra)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.learners.dqn import DoubleDQN

sb3 = pytest.importorskip("stable_baselines3")
from stable_baselines3.common.logger import configure  # noqa: E402
from stable_baselines3.common.type_aliases import ReplayBufferSamples  # noqa: E402

BATCH, HIDDEN, LR = 32, (32, 16), 1e-3


def random_batch(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """CartPole-sized transitions with rewards large enough for the Huber loss's linear part."""
    return {
        "phi": rng.normal(size=(BATCH, 4)).astype(np.float32),
        "action": rng.integers(2, size=BATCH),
        "reward": (5.0 * rng.normal(size=BATCH)).astype(np.float32),
        "phi_next": rng.normal(size=(BATCH, 4)).astype(np.float32),
        "done": (rng.random(BATCH) < 0.2).astype(np.float32),
    }


def as_sb3_samples(batch: dict[str, np.ndarray]) -> ReplayBufferSamples:
    column = {name: torch.as_tensor(values) for name, values in batch.items()}
    return ReplayBufferSamples(
        column["phi"],
        column["action"].reshape(-1, 1),
        column["phi_next"],
        column["done"].reshape(-1, 1),
        column["reward"].reshape(-1, 1),
        None,
    )


@pytest.mark.parametrize("max_grad_norm", [0.25, 10.0])
def test_forty_gradient_steps_match_stable_baselines3(max_grad_norm: float):
    # With Q' = Q before each step, Double DQN's target Q'(s', argmax Q(s', .)) is DQN's
    # max Q'(s', .): what is left to agree on is the Huber loss, the gather, the clipping and
    # Adam. The gradients' norms here are 0.15-0.6: 0.25 clips about half the steps, 10 none.
    torch.set_num_threads(1)
    model = sb3.DQN(
        "MlpPolicy",
        gym.make("CartPole-v1"),
        policy_kwargs={"net_arch": list(HIDDEN)},
        learning_rate=LR,
        batch_size=BATCH,
        max_grad_norm=max_grad_norm,
        device="cpu",
        seed=0,
    )
    model.set_logger(configure(None, []))
    ours = DoubleDQN(
        4, 2, lr=LR, batch_size=BATCH, hidden=HIDDEN, loss="huber", max_grad_norm=max_grad_norm
    )
    ours.net.layers.load_state_dict(model.q_net.q_net.state_dict())
    initial = [p.detach().clone() for p in ours.net.parameters()]
    rng = np.random.default_rng(0)
    for _ in range(40):
        batch = random_batch(rng)
        samples = as_sb3_samples(batch)
        model.replay_buffer.sample = lambda *args, samples=samples, **kwargs: samples
        model.q_net_target.load_state_dict(model.q_net.state_dict())
        ours.copy_target()
        model.train(gradient_steps=1, batch_size=BATCH)
        ours.train_on(batch)
    pairs = zip(ours.net.layers.parameters(), model.q_net.q_net.parameters(), strict=True)
    assert max(float((a - b).detach().abs().max()) for a, b in pairs) < 1e-5
    moved = zip(ours.net.parameters(), initial, strict=True)
    # 40 steps of about 1e-3
    assert max(float((a - b).detach().abs().max()) for a, b in moved) > 1e-2
