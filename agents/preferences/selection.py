"""Which pair of clips to ask about: at random, or where the reward models disagree most.

Candidates are pairs of clips drawn uniformly from the recent episodes (Christiano et al. 2017
draw them from the agent's recent trajectories too). ``random`` asks the first candidate;
``disagreement`` asks the candidate on which the ensemble members' probabilities P(left ≻ right)
vary most (their variance), the pair an answer teaches the most about.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from agents.preferences.clips import Clip
from agents.preferences.reward_model import RewardEnsemble
from agents.preferences.settings import SELECTIONS

Selection = Literal["random", "disagreement"]


def draw_clip(episodes: Sequence[Sequence[Clip]], rng: np.random.Generator) -> Clip:
    """One clip, uniform over the episodes and then over the clips of the episode."""
    clips = episodes[int(rng.integers(len(episodes)))]
    return clips[int(rng.integers(len(clips)))]


def candidate_pairs(
    episodes: Sequence[Sequence[Clip]], n: int, rng: np.random.Generator
) -> list[tuple[Clip, Clip]]:
    """``n`` pairs of distinct clips drawn from ``episodes`` (each a list of its clips)."""
    episodes = [clips for clips in episodes if clips]
    total = sum(len(clips) for clips in episodes)
    if total < 2:
        return []
    pairs = []
    while len(pairs) < n:
        left, right = draw_clip(episodes, rng), draw_clip(episodes, rng)
        if (left.episode, left.first) != (right.episode, right.first):
            pairs.append((left, right))
    return pairs


def disagreement(model: RewardEnsemble, pair: tuple[Clip, Clip]) -> float:
    """The variance of the members' P(left ≻ right) for ``pair``."""
    from agents.preferences.clips import Query

    return float(np.var(model.preference_probabilities(Query(-1, *pair))))


def select_pair(
    pairs: Sequence[tuple[Clip, Clip]], model: RewardEnsemble, selection: Selection
) -> tuple[Clip, Clip] | None:
    """The pair to ask about among ``pairs`` (None when there is none)."""
    if not pairs:
        return None
    if selection == "random":
        return pairs[0]
    if selection != "disagreement":
        raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    scores = [disagreement(model, pair) for pair in pairs]
    return pairs[int(np.argmax(scores))]
