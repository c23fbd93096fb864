"""The policy around the fusion: greedy, or epsilon-greedy with linear decay over episodes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class EpsilonGreedy:
    """Random action with probability epsilon, decayed linearly from ``start`` to ``end``.

    ``start = 0`` is the greedy policy the thesis uses in most experiments; 5.3.3 uses
    0.2 -> 0 and 0.5 -> 0 over the training run, 5.2.2 uses 0.1 -> 0 for SARSA on the taxi.
    """

    start: float = 0.0
    end: float = 0.0
    decay_episodes: int = 1
    """Episodes over which epsilon falls from ``start`` to ``end``."""
    episode: int = 0

    @property
    def epsilon(self) -> float:
        """Epsilon in the current episode."""
        frac = min(1.0, self.episode / max(1, self.decay_episodes))
        return self.start + (self.end - self.start) * frac

    def begin_episode(self, episode: int) -> None:
        """Move epsilon to episode ``episode`` of the run."""
        self.episode = episode

    def explore(self, rng: np.random.Generator, allowed: np.ndarray) -> int | None:
        """A random allowed action with probability epsilon, else None (follow the fusion)."""
        eps = self.epsilon
        if eps > 0.0 and rng.random() < eps:
            return int(rng.choice(np.flatnonzero(allowed)))
        return None

    def state_dict(self) -> dict[str, Any]:
        """The episode epsilon is at (the schedule itself is configuration)."""
        return {"episode": self.episode}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Move epsilon back to the saved episode."""
        if not isinstance(state["episode"], int):
            raise ValueError(f"policy episode must be an int, got {state['episode']!r}")
        self.episode = state["episode"]
