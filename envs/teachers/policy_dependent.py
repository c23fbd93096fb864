"""A feedback teacher for COACH: "better than what the agent usually does" (MacGlashan 2017).

The thesis's oracles judge an action good or bad whatever the agent does. People judge against
the agent's habits: they praise an improvement and fall silent once the good action is what the
agent does anyway. ``PolicyDependentTeacher`` turns any feedback teacher (the oracle teacher or
the human-like one) into such a judge. For the oracle's judgement g(s, a) in {-1, +1} of every
action and the agent's policy pi(. | s), the advantage of the judged action is

    A(s, a) = g(s, a) - sum_b pi(b | s) g(s, b),

which has g's sign and lies in [-2, 2]; each of the inner teacher's feedback events is kept
with probability |A| / 2. Praise of a good action thus fades as the policy settles on it, and
blame of a bad action stays while the policy rarely takes it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from envs.teachers.base import Interaction, Oracle, StepView
from envs.teachers.oracle_teacher import teacher_generators

Policy = Callable[[Any], np.ndarray]
"""pi(. | state): the agent's probability of every action in a state."""


def advantage(oracle: Oracle, env: Any, state: Any, action: int, pi: np.ndarray) -> float:
    """A(s, a) = g(s, a) - E_{b ~ pi} g(s, b) with the oracle's judgements g in {-1, +1}."""
    g = np.array([oracle.feedback(env, state, b) for b in range(len(pi))], dtype=np.float64)
    return float(g[int(action)] - pi @ g)


def agent_policy(agent: Any) -> Policy:
    """pi(. | s) of ``agent``'s feedback model (COACH's actor); uniform for other models."""
    channel = agent.channels["f"]
    probabilities = getattr(channel.learner, "probabilities", None)
    n = agent.n_actions
    if probabilities is None:
        return lambda state: np.full(n, 1.0 / n)
    return lambda state: probabilities(channel.features(state))


class PolicyDependentTeacher:
    """Feedback of ``inner`` kept with probability |A(s, a)| / 2 under the agent's policy."""

    def __init__(self, inner: Any, oracle: Oracle, policy: Policy, seed: int | None = None):
        self.inner = inner
        self.oracle = oracle
        self.policy = policy
        self.kinds = inner.kinds
        self.seed = seed
        self.begin_run(seed)

    def begin_run(self, seed: int | None) -> None:
        """Reseed the inner teacher and the keep-or-drop draws."""
        seed = self.seed if seed is None else seed
        self.inner.begin_run(seed)
        (self._rng,) = teacher_generators(None if seed is None else seed + 2, 1)

    def begin_episode(self, episode: int) -> None:
        """The inner teacher's episode starts."""
        self.inner.begin_episode(episode)

    def react(self, env: Any, view: StepView) -> list[Interaction]:
        """The inner teacher's events, feedback kept by the size of its advantage."""
        events = self.inner.react(env, view)
        kept = []
        for event in events:
            if event.kind == "feedback":
                pi = self.policy(view.state)
                a = advantage(self.oracle, env, view.state, view.planned_action, pi)
                if self._rng.random() >= abs(a) / 2.0:
                    continue
            kept.append(event)
        return kept
