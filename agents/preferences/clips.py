"""What a preference query is made of: clips of recent behaviour, the query, and its answer.

A clip is a stretch of one episode (its first and last step, both included) as the reward model
sees it: the reward features of each step's state and the executed action. It also keeps the
states and the environment's rewards, which a simulated teacher judges and which the page's
replay shows, but which the reward model never reads. A query pairs two clips, shown side by
side as ``left`` and ``right``; the answer is one of :class:`Answer`, and its learning target is
the probability that ``left`` is the better clip (Christiano et al. 2017): 1, 0, 0.5 for "equally
good", and none for "can't tell", which is stored but not learned from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np


class Answer(StrEnum):
    """A teacher's answer to a query."""

    LEFT = "left"
    RIGHT = "right"
    EQUAL = "equal"
    """Both clips are equally good: a target of 0.5."""
    CANT_TELL = "cant_tell"
    """The teacher cannot compare them: stored, not learned from."""

    @property
    def target(self) -> float | None:
        """P(left is better) the reward model is fitted to; None for "can't tell"."""
        return {"left": 1.0, "right": 0.0, "equal": 0.5}.get(self.value)

    @classmethod
    def parse(cls, value: Any) -> Answer:
        """``value`` as an answer; ValueError naming the four answers otherwise."""
        try:
            return cls(value)
        except ValueError:
            known = ", ".join(a.value for a in cls)
            raise ValueError(f"answer must be one of {known}, got {value!r}") from None


@dataclass(frozen=True)
class Clip:
    """Steps ``first`` to ``last`` (inclusive) of episode ``episode``."""

    episode: int
    first: int
    last: int
    phis: np.ndarray
    """Reward features of each step's state, shape (steps, n_features)."""
    actions: np.ndarray
    """The executed action of each step, shape (steps,)."""
    rewards: np.ndarray
    """The environment's reward of each step (for simulated teachers and analysis only)."""
    states: tuple[Any, ...]
    """Each step's state and the state after the last step: steps + 1 entries."""

    def __post_init__(self) -> None:
        n = self.last - self.first + 1
        if n < 1:
            raise ValueError(f"a clip needs first <= last, got {self.first}..{self.last}")
        if len(self.phis) != n or len(self.actions) != n or len(self.rewards) != n:
            raise ValueError(f"clip {self.first}..{self.last} needs {n} features, actions, rewards")
        if len(self.states) != n + 1:
            raise ValueError(f"clip {self.first}..{self.last} needs {n + 1} states")

    @property
    def steps(self) -> int:
        """How many steps the clip shows."""
        return self.last - self.first + 1

    def describe(self) -> dict[str, int]:
        """The clip as the protocol and the database name it: episode, first and last step."""
        return {"episode": self.episode, "first": self.first, "last": self.last}


@dataclass(frozen=True)
class Query:
    """Two clips to compare; ``id`` is unique within a run."""

    id: int
    left: Clip
    right: Clip

    def describe(self) -> dict[str, Any]:
        """The query as plain data: its id and both clips' episode and steps."""
        return {"id": self.id, "left": self.left.describe(), "right": self.right.describe()}


@dataclass(frozen=True)
class Comparison:
    """An answered query, as the reward model learns from it."""

    query: Query
    answer: Answer

    @property
    def target(self) -> float | None:
        """P(left is better), or None when the answer is not learned from."""
        return self.answer.target


def episode_clips(
    episode: int,
    phis: np.ndarray,
    actions: Sequence[int],
    rewards: Sequence[float],
    states: Sequence[Any],
    length: int,
) -> list[Clip]:
    """Every clip of ``length`` steps that fits in one episode (the whole episode if shorter).

    ``phis``, ``actions`` and ``rewards`` have one entry per step, ``states`` one more (the
    state after the last step). Clips start at every step from which ``length`` steps remain.
    """
    n = len(actions)
    if n == 0:
        return []
    length = min(length, n)
    phis = np.asarray(phis, dtype=np.float64)
    actions_arr = np.asarray(actions, dtype=np.int64)
    rewards_arr = np.asarray(rewards, dtype=np.float64)
    return [
        Clip(
            episode,
            start,
            start + length - 1,
            phis[start : start + length],
            actions_arr[start : start + length],
            rewards_arr[start : start + length],
            tuple(states[start : start + length + 1]),
        )
        for start in range(n - length + 1)
    ]
