"""Q from the environment's reward: linear SARSA(lambda) with eligibility traces (thesis 3.2.1)."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from agents.base import restored_array
from agents.models import LinearModel

Traces = Literal["replacing", "accumulating"]


class SarsaLambda:
    """Linear SARSA(lambda): one weight row per action over state features.

    Per transition (s, a, r, s', a'), with the traces ``e`` shaped like the weights:

    - error: ``eps = r + gamma * Q(s', a') - Q(s, a)``, without the bootstrap if s' is terminal;
      when the episode stops without a terminal state and no a' was chosen (truncation),
      the bootstrap is ``max_a Q(s', a)``;
    - traces: ``e = gamma * lam * e``, then the gradient ``phi`` enters the taken action's row:
      ``"accumulating"`` (the default) adds it, as 3.2.1 writes; ``"replacing"`` sets each
      entry to whichever of its decayed trace and ``phi`` is larger in magnitude, which for
      binary features (one-hot, tile coding) is S&B's replacing trace (1 where a feature is
      active) and for non-negative features such as RBFs keeps the trace at most 1. The other
      actions' traces are decayed, not cleared;
    - weights: ``theta += alpha * eps * e``.

    ``alpha`` is the step size of each weight, as written in 3.2.1. With tile coding, Q(s, a) sums
    ``n_tilings`` weights, so one update moves Q(s, a) by ``alpha * n_tilings * eps``; Sutton &
    Barto's "alpha = 0.1/8 for 8 tilings" is ``alpha=0.0125`` here.

    ``init`` is the initial value of Q (the thesis starts Mountain Car at about -120 and the
    gridworld's SRL at -50). Each weight starts at ``init / feature_sum``, which gives Q = init
    exactly for features whose vectors all have that sum (``constant_sum`` of the features: 1 for
    one-hot, ``n_tilings`` for tile coding). Without ``feature_sum`` the sum of the first feature
    vector seen is used.

    Defaults are the thesis's Mountain Car setting (5.2.3): alpha 0.01, gamma 1, lambda 0.9, and
    its accumulating traces (3.2.1: ``xi = gamma lambda xi + grad Q``). Replacing traces are
    Sutton & Barto's choice for Mountain Car with tile coding (docs/results.md compares both).
    """

    def __init__(
        self,
        features_n: int,
        n_actions: int,
        alpha: float = 0.01,
        gamma: float = 1.0,
        lam: float = 0.9,
        init: float = 0.0,
        traces: Traces = "accumulating",
        feature_sum: float | None = None,
    ) -> None:
        if traces not in ("replacing", "accumulating"):
            raise ValueError(f"traces must be 'replacing' or 'accumulating', got {traces!r}")
        if feature_sum is not None and feature_sum == 0:
            raise ValueError("feature_sum must not be 0")
        self.n_actions = int(n_actions)
        self.alpha = float(alpha)
        self.gamma = float(gamma)
        self.lam = float(lam)
        self.init = float(init)
        self.traces: Traces = traces
        weight = 0.0 if feature_sum is None else self.init / feature_sum
        self.model = LinearModel(features_n, n_actions, init=weight)
        self._init_pending = feature_sum is None and self.init != 0.0
        self.e = np.zeros_like(self.model.theta)
        """The eligibility traces, one row per action."""

    def values(self, phi: np.ndarray) -> np.ndarray:
        """Q of every action in the state with features ``phi``."""
        if self._init_pending:
            self._initialise(phi)
        return self.model.values(phi)

    def begin_episode(self) -> None:
        """Clear the eligibility traces."""
        self.e.fill(0.0)

    def update(
        self,
        phi: np.ndarray,
        action: int,
        reward: float,
        phi_next: np.ndarray,
        action_next: int | None,
        terminal: bool,
    ) -> None:
        """One SARSA(lambda) step for the transition (s, a, r, s', a')."""
        if self._init_pending:
            self._initialise(phi)
        theta = self.model.theta
        if terminal:
            bootstrap = 0.0
        elif action_next is None:
            bootstrap = float(np.max(theta @ phi_next))
        else:
            bootstrap = float(theta[action_next] @ phi_next)
        error = reward + self.gamma * bootstrap - float(theta[action] @ phi)  # 3.2.1
        self.e *= self.gamma * self.lam
        row = self.e[action]
        if self.traces == "accumulating":
            row += phi
        else:
            np.copyto(row, phi, where=np.abs(phi) >= np.abs(row))
        theta += (self.alpha * error) * self.e

    def state_dict(self) -> dict[str, Any]:
        """The weights, the eligibility traces, and whether Q still waits for its start value."""
        return {"model": self.model.state_dict(), "e": self.e, "init_pending": self._init_pending}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the weights and traces of a saved learner of the same shape."""
        self.model.load_state_dict(state["model"])
        self.e = restored_array("e", state["e"], self.model.theta.shape, np.float64)
        if not isinstance(state["init_pending"], bool):
            raise ValueError(f"init_pending must be a bool, got {state['init_pending']!r}")
        self._init_pending = state["init_pending"]

    def _initialise(self, phi: np.ndarray) -> None:
        total = float(np.sum(phi))
        if total != 0.0:
            self.model.theta.fill(self.init / total)
            self._init_pending = False
