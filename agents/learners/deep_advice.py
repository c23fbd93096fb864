"""A from human advice with a neural network: DeepAdvice (thesis 3.2.3)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.nn import functional

from agents.networks import NetworkLearner
from agents.replay import ReplayMemory


def advice_target(action: int, n_actions: int) -> np.ndarray:
    """T: 1 for the advised action, 0 for every other (thesis 3.2.3)."""
    target = np.zeros(n_actions, dtype=np.float32)
    target[action] = 1.0
    return target


def advice_loss(predicted: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """1/(|A| N) sum_j sum_i (T_j - A(f_{s_j, a_i}))^2 over a batch of states (thesis 3.2.3)."""
    return functional.mse_loss(predicted, targets)


class DeepAdvice(NetworkLearner):
    """DeepAdvice: a network A regressed onto one-hot advice, replayed from an advice memory.

    Args:
        n_inputs: length of the feature vector.
        n_actions: number of discrete actions, one network output each.
        lr: Adam step size (thesis 5.3.3: 1e-3).
        batch_size: records per replay step; replay waits until the memory holds this many
            (thesis 5.3.3: 64).
        memory_size: (features, target) records the memory holds.
        hidden: hidden layer sizes (thesis 5.3.3: 150 and 120).
        seed: seeds the initial parameters and the replay sampling.
        replay_every: replay on every ``replay_every``-th step without advice.
        device: torch device of the network.
        activation: hidden layer activation.
    """

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        lr: float = 1e-3,
        batch_size: int = 64,
        memory_size: int = 10_000,
        hidden: Sequence[int] = (150, 120),
        seed: int = 0,
        replay_every: int = 1,
        device: str | torch.device = "cpu",
        activation: str = "relu",
    ) -> None:
        if batch_size > memory_size:
            raise ValueError(f"batch_size ({batch_size}) > memory_size ({memory_size})")
        memory = ReplayMemory(
            memory_size, {"phi": ((n_inputs,), np.float32), "target": ((n_actions,), np.float32)}
        )
        super().__init__(n_inputs, n_actions, memory, lr, hidden, activation, seed, device)
        self.batch_size = batch_size
        self.replay_every = replay_every
        self.n_idle = 0

    def update(self, phi: np.ndarray, action: int) -> None:
        """One gradient step towards the one-hot target of ``action``; remember (phi, target)."""
        target = advice_target(action, self.n_actions)
        self.train_on({"phi": np.asarray(phi)[None], "target": target[None]})
        self.memory.push(phi=phi, target=target)

    def idle(self) -> None:
        """A step without advice: replay a batch of remembered advice once enough is stored."""
        self.n_idle += 1
        if len(self.memory) >= self.batch_size and self.n_idle % self.replay_every == 0:
            self.train_on(self.memory.sample(self.batch_size, self.rng))

    def train_on(self, batch: dict[str, np.ndarray]) -> float:
        """One gradient step on the batch's squared error to its targets; returns the error."""
        predicted = self.net(self.tensor(batch["phi"]))
        return self.step(advice_loss(predicted, self.tensor(batch["target"])))
