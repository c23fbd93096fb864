"""A from human advice: the linear Advice model and SRL's one-shot advice table (thesis 3.2.3)."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.models import LinearModel, TableModel


class Advice:
    """A linear model fitted so the advised action has value 1 and the others 0.

    For advice ``a*`` in the state with features ``phi`` the target is ``T_a = 1`` if a == a*,
    else 0, and the loss is the mean squared error over the actions, ``1/|A| sum_a (T_a -
    theta_a . phi)**2``. Its gradient step is ``theta_a += alpha * (T_a - theta_a . phi) * phi``
    for every action: the constant 2/|A| of the gradient is absorbed into ``alpha``, so alpha
    means the same per action row as TAMER's.

    ``alpha`` defaults to 0.1, the thesis's Mountain Car setting (table 5.2).
    """

    def __init__(self, n_features: int, n_actions: int, alpha: float = 0.1) -> None:
        self.n_actions = int(n_actions)
        self.alpha = float(alpha)
        self.model = LinearModel(n_features, n_actions)

    def values(self, phi: np.ndarray) -> np.ndarray:
        """A of every action in the state with features ``phi``."""
        return self.model.values(phi)

    def begin_episode(self) -> None:
        """Nothing belongs to one episode only."""

    def update(self, phi: np.ndarray, action: int) -> None:
        """Learn that ``action`` is the advised action in the state with features ``phi``."""
        target = np.zeros(self.n_actions)
        target[action] = 1.0
        error = target - self.model.values(phi)  # 3.2.3, one error per action
        self.model.theta += self.alpha * np.multiply.outer(error, phi)

    def idle(self) -> None:
        """A step without advice changes nothing (the linear model does not replay)."""

    def state_dict(self) -> dict[str, Any]:
        """The model's weights."""
        return {"model": self.model.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the weights of a saved model of the same shape."""
        self.model.load_state_dict(state["model"])


class SRLTable:
    """SRL's advice (3.2.3): the advised action has value 1 for the next decision only.

    The agent calls ``update(phi, action)`` when advice arrives, takes ``values(phi)`` (and
    ``advised``, for SRL's weight ``w_A = 1 if advice provided``) for the decision of that step,
    and then ``consume()``, so the advice is used once. ``idle()``, a step without advice, also
    clears it, so a stale advice never reaches a later decision.
    """

    def __init__(self, n_actions: int) -> None:
        self.n_actions = int(n_actions)
        self.model = TableModel(n_actions)

    @property
    def advised(self) -> int | None:
        """The advice held for the next decision, or None."""
        return self.model.advised

    def values(self, phi: np.ndarray) -> np.ndarray:
        """1 for the advised action and 0 for the others; all 0 without advice."""
        return self.model.values()

    def begin_episode(self) -> None:
        """Advice given in one episode does not reach the next."""
        self.model.clear()

    def update(self, phi: np.ndarray, action: int) -> None:
        """Hold ``action`` as the advice for the next decision."""
        self.model.set(action)

    def consume(self) -> None:
        """The decision that used the advice was made: forget it."""
        self.model.clear()

    def idle(self) -> None:
        """A step passed without advice: forget any advice still held."""
        self.model.clear()

    def state_dict(self) -> dict[str, Any]:
        """The advice held for the next decision."""
        return {"model": self.model.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Hold the saved advice again."""
        self.model.load_state_dict(state["model"])
