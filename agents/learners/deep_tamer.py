"""F from human feedback with a neural network: DeepTAMER (thesis 2.2.2, 3.2.2)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from agents.networks import NetworkLearner
from agents.replay import ReplayMemory


def weighted_feedback_loss(
    predicted: torch.Tensor, feedback: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """(1/|I|) sum_i w_i (F_i - F(f_{s_i, a_i}))^2 over the credited steps (thesis 3.2.2)."""
    # Unlike linear TAMER, each step gets its own squared error, weighted after squaring.
    return torch.mean(weights * (feedback - predicted) ** 2)


class DeepTamer(NetworkLearner):
    """DeepTAMER: a network F learned from credited feedback and replayed from a feedback memory.

    Args:
        n_inputs: length of the feature vector.
        n_actions: number of discrete actions, one network output each.
        lr: Adam step size (thesis 5.3.3: 1e-3).
        batch_size: records per replay step; replay waits until the memory holds this many
            (thesis 5.3.3: 64).
        memory_size: credited (features, action, feedback, weight) records the memory holds.
        hidden: hidden layer sizes (thesis 5.3.3: 150 and 120).
        seed: seeds the initial parameters and the replay sampling.
        replay_every: replay on every ``replay_every``-th step without feedback.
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
            memory_size,
            {
                "phi": ((n_inputs,), np.float32),
                "action": ((), np.int64),
                "feedback": ((), np.float32),
                "weight": ((), np.float32),
            },
        )
        super().__init__(n_inputs, n_actions, memory, lr, hidden, activation, seed, device)
        self.batch_size = batch_size
        self.replay_every = replay_every
        self.n_idle = 0

    def update(self, value: float, credited: list[tuple[np.ndarray, int, float]]) -> None:
        """One gradient step towards ``value`` on the steps with weight > 0; remember them."""
        credited = [(phi, action, weight) for phi, action, weight in credited if weight > 0]
        if not credited:
            return
        phi, actions, weights = zip(*credited, strict=True)
        self.train_on(
            {
                "phi": np.stack(phi),
                "action": np.asarray(actions),
                "feedback": np.full(len(credited), value),
                "weight": np.asarray(weights),
            }
        )
        for phi_i, action_i, weight_i in credited:
            self.memory.push(phi=phi_i, action=action_i, feedback=value, weight=weight_i)

    def idle(self) -> None:
        """A step without feedback: replay a batch of remembered feedback once enough is stored."""
        self.n_idle += 1
        if len(self.memory) >= self.batch_size and self.n_idle % self.replay_every == 0:
            self.train_on(self.memory.sample(self.batch_size, self.rng))

    def loss(self, batch: dict[str, np.ndarray]) -> torch.Tensor:
        """The weighted squared feedback error of a batch of (phi, action, feedback, weight)."""
        actions = self.tensor(batch["action"], torch.int64).unsqueeze(1)
        predicted = self.net(self.tensor(batch["phi"])).gather(1, actions).squeeze(1)
        return weighted_feedback_loss(
            predicted, self.tensor(batch["feedback"]), self.tensor(batch["weight"])
        )

    def train_on(self, batch: dict[str, np.ndarray]) -> float:
        """One gradient step on the batch's weighted feedback error; returns the error."""
        return self.step(self.loss(batch))
