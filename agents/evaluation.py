"""Evaluation of a learned policy: greedy, without interaction and without updates (thesis 5.2)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from agents.agent import FusionAgent
from agents.episode import Episode, run_episode


@dataclass
class Evaluation:
    """Returns, steps, success and how each evaluation episode ended.

    ``terminated[i]`` is True when the environment ended episode i (a goal, a crash, a landing);
    ``truncated[i]`` when its time limit cut it off first. An episode that reaches a terminal
    state on its last allowed step counts as terminated, so the two never both hold.
    """

    returns: list[float] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    success: list[bool | None] = field(default_factory=list)
    terminated: list[bool] = field(default_factory=list)
    truncated: list[bool] = field(default_factory=list)

    @property
    def mean_return(self) -> float:
        """The mean evaluation return."""
        return float(np.mean(self.returns)) if self.returns else float("nan")

    @property
    def success_rate(self) -> float | None:
        """The fraction of successful episodes, for envs that tell success."""
        known = [s for s in self.success if s is not None]
        return float(np.mean(known)) if known else None

    @property
    def truncated_rate(self) -> float | None:
        """The fraction of episodes the time limit ended: the thesis's "no goal" (5.2.1)."""
        return float(np.mean(self.truncated)) if self.truncated else None


def evaluate(
    agent: FusionAgent,
    env: gym.Env,
    episodes: int = 25,
    seed: int = 0,
    model: str = "fused",
) -> Evaluation:
    """Run ``agent``'s learned policy greedily for ``episodes`` episodes; the agent is untouched.

    ``model`` selects what acts: ``"fused"`` (all models, weights without interaction) or ``"q"``
    (the reward model alone, as the thesis evaluates its combined algorithms in 5.3.3).
    """
    twin = agent.frozen(model=model, seed=seed)
    result = Evaluation()
    for i in range(episodes):
        episode = Episode(env, twin, kinds=(), veto=False)
        run_episode(episode, None, step_wait=1.0, seed=seed + i)
        result.returns.append(episode.ret)
        result.steps.append(len(episode.steps))
        result.success.append(episode.success)
        result.terminated.append(episode.outcome == "terminated")
        result.truncated.append(episode.outcome == "truncated")
    return result


def greedy_returns(learner: Any, env: gym.Env, episodes: int, seed: int) -> list[float]:
    """Returns of episodes played greedily by a bare value learner (anything with
    ``values(obs)``, e.g. a ``DoubleDQN``) from env seeds ``seed``, ``seed + 1``, ..."""
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(int(np.argmax(learner.values(obs))))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns
