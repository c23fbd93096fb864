"""F from human feedback: TAMER's linear update on credited features (thesis 3.2.2)."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.models import LinearModel


class Tamer:
    """TAMER: a linear model of the participant's feedback, fitted to the credited actions.

    Feedback ``h`` credited to the actions (phi_i, a_i) with weights w_i (``agents.credit``) is
    compared with the model's value of the weighted state-action features, ``F(sum_i w_i
    f_{s_i,a_i})`` in the state-action convention of appendix A. Per action row a, the credited
    features are ``x_a = sum_{i: a_i = a} w_i phi_i``; the error is ``eps = h - sum_a theta_a .
    x_a`` and the step ``theta_a += alpha * eps * x_a`` is gradient descent on eps**2 / 2.

    ``alpha`` defaults to 0.1, the thesis's Mountain Car and gridworld setting (tables 5.1, 5.2).
    """

    def __init__(self, n_features: int, n_actions: int, alpha: float = 0.1) -> None:
        self.n_actions = int(n_actions)
        self.alpha = float(alpha)
        self.model = LinearModel(n_features, n_actions)

    def values(self, phi: np.ndarray) -> np.ndarray:
        """F of every action in the state with features ``phi``."""
        return self.model.values(phi)

    def begin_episode(self) -> None:
        """Nothing belongs to one episode only."""

    def credited_features(self, credited: list[tuple[np.ndarray, int, float]]) -> np.ndarray:
        """``x``: the weighted sum of the credited features, one row per action."""
        x = np.zeros_like(self.model.theta)
        for phi, action, weight in credited:
            x[action] += weight * phi
        return x

    def update(self, value: float, credited: list[tuple[np.ndarray, int, float]]) -> None:
        """Learn from feedback ``value`` credited to (features, action, weight) triples."""
        if not credited:
            return
        x = self.credited_features(credited)
        error = value - float(np.sum(self.model.theta * x))  # 3.2.2
        self.model.theta += (self.alpha * error) * x

    def idle(self) -> None:
        """A step without feedback changes nothing (TAMER does not replay)."""

    def state_dict(self) -> dict[str, Any]:
        """The model's weights."""
        return {"model": self.model.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the weights of a saved model of the same shape."""
        self.model.load_state_dict(state["model"])
