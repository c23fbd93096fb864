"""The small protocols the parts of the framework (thesis figure 3.1) meet at.

Features turn a state into a vector that encodes the state only; every model has one output per
action (the thesis's convention, appendix A). A learner owns one model and the update rule of one
information channel: Q from the environment's reward, F from feedback, A from advice.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class Features(Protocol):
    """Maps an environment state to a 1-D float vector of length ``n_features``."""

    n_features: int

    def __call__(self, state: Any) -> np.ndarray: ...


class Learner(Protocol):
    """One value model and its update rule; ``values`` gives one value per action."""

    n_actions: int

    def values(self, phi: np.ndarray) -> np.ndarray:
        """The model's value of every action in the state with features ``phi``."""
        ...

    def begin_episode(self) -> None:
        """Clear what belongs to one episode only (eligibility traces)."""
        ...


class RewardLearner(Learner, Protocol):
    """Q: learned from the environment's reward (SARSA(lambda), Double DQN)."""

    def update(
        self,
        phi: np.ndarray,
        action: int,
        reward: float,
        phi_next: np.ndarray,
        action_next: int | None,
        terminal: bool,
    ) -> None:
        """Learn from one transition; ``action_next`` is the action chosen in the next state."""
        ...


class FeedbackLearner(Learner, Protocol):
    """F: learned from human feedback (TAMER, DeepTAMER)."""

    def update(self, value: float, credited: list[tuple[np.ndarray, int, float]]) -> None:
        """Learn from feedback ``value`` credited to (features, action, weight) triples."""
        ...

    def idle(self) -> None:
        """A step passed without feedback (DeepTAMER replays from its memory here)."""
        ...


class AdviceLearner(Learner, Protocol):
    """A: learned from human advice (Advice, DeepAdvice, SRL's table)."""

    def update(self, phi: np.ndarray, action: int) -> None:
        """Learn that ``action`` is the advised action in the state with features ``phi``."""
        ...

    def idle(self) -> None:
        """A step passed without advice (DeepAdvice replays; SRL's table forgets its advice)."""
        ...
