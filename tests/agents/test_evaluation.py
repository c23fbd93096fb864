"""Greedy evaluation: how each episode ended, terminated by the env or truncated by its limit."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from agents.agent import Channel, FusionAgent
from agents.evaluation import evaluate
from agents.features import Identity
from agents.learners.sarsa import SarsaLambda
from agents.weights import FixedWeights


class Corridor(gym.Env):
    """One cell forward per step whatever the action; cell ``length`` ends the episode.

    The episode of seed s has length ``lengths[s % len(lengths)]``. Like Mountain Car, the time
    limit is checked after the goal, so a goal on the last allowed step sets both flags.
    """

    observation_space = gym.spaces.Box(0.0, 10.0, (1,), np.float64)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, lengths: list[int], max_steps: int) -> None:
        self.lengths = lengths
        self.max_steps = max_steps

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.length = self.lengths[(seed or 0) % len(self.lengths)]
        self.position = 0
        return np.array([0.0]), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.position += 1
        terminated = self.position >= self.length
        truncated = self.position >= self.max_steps
        return np.array([float(self.position)]), -1.0, terminated, truncated, {}


def walker() -> FusionAgent:
    """A reward-only agent; in the corridor its choice of action changes nothing."""
    learner = SarsaLambda(1, 2)
    return FusionAgent("sarsa", 2, {"q": Channel(Identity(1), learner)}, FixedWeights(q=1.0))


def test_goal_on_the_last_allowed_step_is_terminated_not_truncated():
    # Limit 3 steps; seeds 0, 1, 2 walk corridors of 2, 3 and 4 cells.
    env = Corridor([2, 3, 4], max_steps=3)
    result = evaluate(walker(), env, episodes=3, seed=0)
    assert result.steps == [2, 3, 3]
    assert result.returns == [-2.0, -3.0, -3.0]
    assert result.terminated == [True, True, False]
    assert result.truncated == [False, False, True]
    assert result.truncated_rate == pytest.approx(1 / 3)


def test_all_episodes_cut_by_the_limit():
    result = evaluate(walker(), Corridor([9], max_steps=4), episodes=2)
    assert result.steps == [4, 4]
    assert result.terminated == [False, False]
    assert result.truncated_rate == 1.0


def test_no_episodes_no_rate():
    result = evaluate(walker(), Corridor([2], max_steps=4), episodes=0)
    assert result.truncated_rate is None
    assert np.isnan(result.mean_return)
