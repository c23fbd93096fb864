"""The value models of the framework (thesis 3): linear in the features, or a table of advice.

``LinearModel`` keeps one weight row per action, the |A| x N matrix of appendix A; its value of
action a is ``theta[a] @ phi``, so its gradient with respect to ``theta[a]`` is ``phi`` (and zero
for the other rows). ``TableModel`` is SRL's advice table (3.2.3): 1 for the advised action, 0
for the others.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.base import restored_array


class LinearModel:
    """Q, F or A as ``theta @ phi``: one weight row per action over state features."""

    def __init__(self, n_features: int, n_actions: int, init: float = 0.0) -> None:
        self.n_features = int(n_features)
        self.n_actions = int(n_actions)
        self.theta = np.full((self.n_actions, self.n_features), float(init))
        """The weights, one row per action; ``init`` is the value of every weight."""

    def values(self, phi: np.ndarray) -> np.ndarray:
        """The value of every action in the state with features ``phi``."""
        return self.theta @ phi

    def value(self, phi: np.ndarray, action: int) -> float:
        """The value of ``action`` in the state with features ``phi``."""
        return float(self.theta[action] @ phi)

    def gradient(self, phi: np.ndarray, action: int) -> np.ndarray:
        """The gradient of ``value(phi, action)`` with respect to ``theta[action]``: ``phi``."""
        return phi

    def state_dict(self) -> dict[str, Any]:
        """The weights."""
        return {"theta": self.theta}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the weights of a model of the same shape."""
        self.theta = restored_array("theta", state["theta"], self.theta.shape, np.float64)


class TableModel:
    """SRL's advice model: value 1 for the advised action and 0 for the others, while set."""

    def __init__(self, n_actions: int) -> None:
        self.n_actions = int(n_actions)
        self.advised: int | None = None
        """The advised action, or None when no advice is held."""

    def set(self, action: int) -> None:
        """Hold ``action`` as the advised action."""
        if not 0 <= action < self.n_actions:
            raise ValueError(f"advised action {action} outside 0..{self.n_actions - 1}")
        self.advised = int(action)

    def clear(self) -> None:
        """Forget the advice."""
        self.advised = None

    def state_dict(self) -> dict[str, Any]:
        """The advice held (None for none)."""
        return {"advised": self.advised}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Hold the saved advice again."""
        advised = state["advised"]
        if advised is None:
            self.clear()
        elif isinstance(advised, int) and not isinstance(advised, bool):
            self.set(advised)
        else:
            raise ValueError(f"advised must be an action or None, got {advised!r}")

    def values(self) -> np.ndarray:
        """1 for the advised action, 0 for the others (all 0 without advice)."""
        v = np.zeros(self.n_actions)
        if self.advised is not None:
            v[self.advised] = 1.0
        return v
