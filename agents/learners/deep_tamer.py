"""F from human feedback with a neural network: DeepTAMER (thesis 2.2.2, 3.2.2)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from agents.learners.human_replay import HumanReplayLearner


def weighted_feedback_loss(
    predicted: torch.Tensor, feedback: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """(1/|I|) sum_i w_i (F_i - F(f_{s_i, a_i}))^2 over the credited steps (thesis 3.2.2)."""
    # Unlike linear TAMER, each step gets its own squared error, weighted after squaring.
    return torch.mean(weights * (feedback - predicted) ** 2)


class DeepTamer(HumanReplayLearner):
    """DeepTAMER: a network F learned from credited feedback and replayed from a feedback memory.

    Its memory holds credited (features, action, feedback, weight) records; the arguments are
    ``HumanReplayLearner``'s.
    """

    @staticmethod
    def memory_fields(n_inputs: int, n_actions: int) -> dict[str, tuple[tuple[int, ...], Any]]:
        """Credited steps: features, action, the feedback and its credit weight."""
        return {
            "phi": ((n_inputs,), np.float32),
            "action": ((), np.int64),
            "feedback": ((), np.float32),
            "weight": ((), np.float32),
        }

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
