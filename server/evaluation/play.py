"""One evaluation played: the checkpointed agent, frozen, in a fresh env of its condition.

The episodes are ``agents.evaluation.evaluate``'s, unchanged; a wrapper around the env only
watches them end, so that the worker can write the returns so far while the rest still plays.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from agents.agent import FusionAgent
from agents.evaluation import Evaluation, evaluate
from envs import make_env
from server.evaluation.queue import EvaluationJob

PROGRESS_EVERY = 10
"""Episodes between two progress reports of a running evaluation."""

Report = Callable[[list[float], list[bool | None]], None]
"""Called with the returns and successes of the episodes played so far."""


class EpisodeWatch(gym.Wrapper):
    """Passes everything through; calls ``on_end(return, success)`` when an episode ends."""

    def __init__(self, env: gym.Env, on_end: Callable[[float, bool | None], None]) -> None:
        super().__init__(env)
        self.on_end = on_end
        self.has_success = env.unwrapped.study.has_success
        self._ret = 0.0

    def reset(self, **kwargs: Any) -> Any:
        """Reset the env and the return."""
        self._ret = 0.0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        """Step the env; at the episode's end, tell its return and success."""
        state, reward, terminated, truncated, info = self.env.step(action)
        self._ret += float(reward)
        if terminated or truncated:
            success = bool(info.get("success", False)) if self.has_success else None
            self.on_end(self._ret, success)
        return state, reward, terminated, truncated, info


def play(
    job: EvaluationJob, report: Report | None = None, every: int = PROGRESS_EVERY
) -> Evaluation:
    """Evaluate the job's agent for ``job.episodes`` episodes; ``report`` every ``every``."""
    agent = FusionAgent.load(job.agent)
    returns: list[float] = []
    successes: list[bool | None] = []

    def on_end(ret: float, success: bool | None) -> None:
        returns.append(ret)
        successes.append(success)
        if report is not None and len(returns) % every == 0 and len(returns) < job.episodes:
            report(list(returns), list(successes))

    env = EpisodeWatch(make_env(job.env), on_end)
    try:
        return evaluate(agent, env, episodes=job.episodes, seed=job.seed, model=job.model)
    finally:
        env.close()
