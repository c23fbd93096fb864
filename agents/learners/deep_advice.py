"""A from human advice with a neural network: DeepAdvice (thesis 3.2.3)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch.nn import functional

from agents.learners.human_replay import HumanReplayLearner


def advice_target(action: int, n_actions: int) -> np.ndarray:
    """T: 1 for the advised action, 0 for every other (thesis 3.2.3)."""
    target = np.zeros(n_actions, dtype=np.float32)
    target[action] = 1.0
    return target


def advice_loss(predicted: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """1/(|A| N) sum_j sum_i (T_j - A(f_{s_j, a_i}))^2 over a batch of states (thesis 3.2.3)."""
    return functional.mse_loss(predicted, targets)


class DeepAdvice(HumanReplayLearner):
    """DeepAdvice: a network A regressed onto one-hot advice, replayed from an advice memory.

    Its memory holds (features, target) records; the arguments are ``HumanReplayLearner``'s.
    """

    @staticmethod
    def memory_fields(n_inputs: int, n_actions: int) -> dict[str, tuple[tuple[int, ...], Any]]:
        """Advised states: features and the one-hot target."""
        return {"phi": ((n_inputs,), np.float32), "target": ((n_actions,), np.float32)}

    def update(self, phi: np.ndarray, action: int) -> None:
        """One gradient step towards the one-hot target of ``action``; remember (phi, target)."""
        target = advice_target(action, self.n_actions)
        self.train_on({"phi": np.asarray(phi)[None], "target": target[None]})
        self.memory.push(phi=phi, target=target)

    def train_on(self, batch: dict[str, np.ndarray]) -> float:
        """One gradient step on the batch's squared error to its targets; returns the error."""
        predicted = self.net(self.tensor(batch["phi"]))
        return self.step(advice_loss(predicted, self.tensor(batch["target"])))
