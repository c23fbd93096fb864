"""What DeepTAMER and DeepAdvice share: a network learned from human input as it arrives and
replayed from a memory of that input on the steps without any (thesis 3.2.2, 3.2.3, 5.3.3)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from agents.networks import NetworkLearner
from agents.replay import ReplayMemory


class HumanReplayLearner(NetworkLearner):
    """A network trained on each human input and on replayed batches of earlier ones.

    Args:
        n_inputs: length of the feature vector.
        n_actions: number of discrete actions, one network output each.
        lr: Adam step size (thesis 5.3.3: 1e-3).
        batch_size: records per replay step; replay waits until the memory holds this many
            (thesis 5.3.3: 64).
        memory_size: records the memory holds.
        hidden: hidden layer sizes (thesis 5.3.3: 150 and 120).
        seed: seeds the initial parameters and the replay sampling.
        replay_every: replay on every ``replay_every``-th step without input.
        device: torch device of the network.
        activation: hidden layer activation.
        image_shape: (channels, height, width) when the features are frames: the network then
            starts with convolutions (``agents.networks.ConvNet``).
    """

    _counters = ("n_idle",)

    @staticmethod
    def memory_fields(n_inputs: int, n_actions: int) -> dict[str, tuple[tuple[int, ...], Any]]:
        """The memory's record: field name → (shape, dtype)."""
        raise TypeError("a human replay learner names the fields of its memory")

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
        image_shape: Sequence[int] | None = None,
    ) -> None:
        if batch_size > memory_size:
            raise ValueError(f"batch_size ({batch_size}) > memory_size ({memory_size})")
        memory = ReplayMemory(memory_size, self.memory_fields(n_inputs, n_actions))
        super().__init__(
            n_inputs, n_actions, memory, lr, hidden, activation, seed, device, image_shape
        )
        self.batch_size = batch_size
        self.replay_every = replay_every
        self.n_idle = 0

    def idle(self) -> None:
        """A step without input: replay a batch of remembered input once enough is stored."""
        self.n_idle += 1
        if len(self.memory) >= self.batch_size and self.n_idle % self.replay_every == 0:
            self.train_on(self.memory.sample(self.batch_size, self.rng))

    def train_on(self, batch: dict[str, np.ndarray]) -> float:
        """One gradient step on a batch; returns its loss."""
        raise TypeError("a human replay learner defines its loss")
