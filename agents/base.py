"""The small protocols the parts of the framework (thesis figure 3.1) meet at.

Features turn a state into a vector that encodes the state only; every model has one output per
action (the thesis's convention, appendix A). A learner owns one model and the update rule of one
information channel: Q from the environment's reward, F from feedback, A from advice.

Every part with a learning state also meets ``Stateful``: ``state_dict()`` gives that state as
plain data (numbers, strings, lists, dicts with string keys, numpy arrays, and torch state dicts)
and ``load_state_dict`` puts it back into a part built from the same configuration, in the style
of torch. ``agents.checkpoint`` writes and reads that data; a part never sees the file format.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class Stateful(Protocol):
    """A part whose learning state is plain data (see the module docstring)."""

    def state_dict(self) -> dict[str, Any]:
        """The part's learning state; arrays are the part's own, not copies."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`state_dict` of a part with the same configuration."""
        ...


def restored_array(what: str, value: Any, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    """``value`` as a fresh array of ``shape`` and ``dtype``; ValueError naming ``what`` if not."""
    if not isinstance(value, np.ndarray):
        raise ValueError(f"{what} must be an array, got {type(value).__name__}")
    if value.shape != tuple(shape):
        raise ValueError(f"{what} has shape {value.shape}, expected {tuple(shape)}")
    if value.dtype != np.dtype(dtype):
        raise ValueError(f"{what} has dtype {value.dtype}, expected {np.dtype(dtype)}")
    return value.copy()


class Features(Protocol):
    """Maps an environment state to a 1-D float vector of length ``n_features``.

    Features hold no learning state: a checkpoint rebuilds them from their configuration.
    """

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
