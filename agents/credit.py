"""Credit assignment of human feedback to the actions it judged (thesis 3.2.2, 5.2.1, 5.2.3).

A participant reacts to what was on screen some time ago, so one piece of feedback is shared by
the actions shown shortly before it. Two rules:

- ``uniform_credit``: the delay of the reaction is Uniform(min_react, max_react); each action's
  weight is the probability that the reaction delay points into its time on screen (TAMER's rule,
  the thesis's user studies with min_react = 0.2 s and max_react = 0.9 s).
- ``last_k_credit``: the last k actions share the feedback equally, 1/k each (the thesis's
  simulations: k = 1, "the last performed action", for the grids; k = 5 for Mountain Car).

Both give weights that sum to at most 1, so the credited feature vector sum_i w_i f_i that TAMER
evaluates keeps the scale of a single feature vector: with 1 each instead of 1/k, a model fitted
to ``F(sum_i w_i f_i) = +-1`` would learn values k times too small for single actions.

``CreditWindow`` is what the agent keeps: the recent actions with their time on screen, bounded
so its cost does not grow with the episode. In a simulation the times are exact; in a browser
each step's time on screen is first predicted and then ``revise``d when the page reports the
paint, and the window ``retain``s entries long enough for key presses stamped before the latest
frame (a round trip plus the display delay).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

CreditRule = Literal["uniform", "last_k"]

_RESOLUTION = 1e-9
"""Overlaps shorter than this many seconds count as none."""


def uniform_credit(
    on_screen: Sequence[tuple[float, float]],
    feedback_time: float,
    min_react: float = 0.2,
    max_react: float = 0.9,
) -> np.ndarray:
    """Weight of each action shown during ``[start, end)`` for feedback at ``feedback_time``.

    w_i = P(delay in (feedback_time - end_i, feedback_time - start_i]) for delay ~ Uniform(
    min_react, max_react), the integral of 3.2.2: the length of the overlap of
    [feedback_time - max_react, feedback_time - min_react] with [start_i, end_i), divided by
    max_react - min_react. Overlaps under a nanosecond (float rounding) count as none.
    """
    _check_react(min_react, max_react)
    if len(on_screen) == 0:
        return np.zeros(0)
    times = np.asarray(on_screen, dtype=np.float64).reshape(-1, 2)
    earliest, latest = feedback_time - max_react, feedback_time - min_react
    overlap = np.minimum(times[:, 1], latest) - np.maximum(times[:, 0], earliest)
    # Rounding (1.1 - 0.2 > 0.9) must not hand a sliver of credit to an action that appeared
    # exactly at the window's edge.
    overlap[overlap < _RESOLUTION] = 0.0
    return overlap / (max_react - min_react)


def last_k_credit(n: int, k: int) -> np.ndarray:
    """Weights of ``n`` actions, oldest first, when the last ``k`` share the feedback: 1/k each.

    With fewer than k actions (the start of an episode) the missing actions' share is not handed
    to the others, as with the uniform rule, whose weights sum to less than 1 there too.
    """
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    weights = np.zeros(n)
    weights[max(n - k, 0) :] = 1.0 / k
    return weights


def _check_react(min_react: float, max_react: float) -> None:
    if not 0.0 <= min_react < max_react:
        raise ValueError(
            f"need 0 <= min_react < max_react, got min_react={min_react}, max_react={max_react}"
        )


class CreditWindow:
    """The recent actions and their time on screen, from which feedback credit is computed.

    The agent calls ``shown(step, phi, action, t)`` when the action planned at ``step`` appears on
    screen at time t (which ends the previous action's time on screen), ``end(t)`` when the
    screen stops showing the current action (the episode ended), and ``credit(t)`` when feedback
    arrives at t. ``reset()`` empties the window, e.g. at a new episode.

    Entries that can no longer receive credit are forgotten: those that left the screen more
    than ``max_react + retain`` before the latest time seen (feedback is assumed not to be
    time-stamped earlier than that), with ``last_k`` always keeping the last ``k``. With
    ``retain = 0`` and ``last_k`` just the last ``k`` are kept.
    """

    retain: float = 0.0
    """Seconds entries are kept beyond ``max_react`` (class default for older checkpoints)."""

    def __init__(
        self,
        rule: CreditRule = "uniform",
        min_react: float = 0.2,
        max_react: float = 0.9,
        k: int = 1,
        retain: float = 0.0,
    ) -> None:
        if rule not in ("uniform", "last_k"):
            raise ValueError(f"credit rule must be 'uniform' or 'last_k', got {rule!r}")
        _check_react(min_react, max_react)
        if k < 1:
            raise ValueError(f"k must be at least 1, got {k}")
        if retain < 0:
            raise ValueError(f"retain must be at least 0, got {retain}")
        self.rule: CreditRule = rule
        self.min_react = float(min_react)
        self.max_react = float(max_react)
        self.k = int(k)
        self.retain = float(retain)
        # [step, phi, action, start, end]; end is None while the action is still on screen.
        fixed = rule == "last_k" and not retain
        self._entries: deque[list] = deque(maxlen=self.k if fixed else None)
        self._latest = -np.inf

    def retaining(self, retain: float) -> CreditWindow:
        """An empty window with this rule that keeps entries ``retain`` seconds longer."""
        return CreditWindow(self.rule, self.min_react, self.max_react, self.k, retain)

    def __len__(self) -> int:
        return len(self._entries)

    def shown(self, step: int, phi: np.ndarray, action: int, t: float) -> None:
        """Record that the action planned at ``step`` (state features ``phi``) appeared at ``t``."""
        self.end(t)
        self._entries.append([step, phi, action, float(t), None])

    def end(self, t: float) -> None:
        """The action on screen stops being shown at ``t``."""
        if self._entries and self._entries[-1][4] is None:
            self._entries[-1][4] = float(t)
        self._latest = max(self._latest, float(t))
        self._forget()

    def revise(self, step: int, t: float) -> bool:
        """``step`` was measured on screen from ``t``: its start, and the end of the step before.

        Returns False when the step is no longer (or not yet) in the window.
        """
        previous = None
        for entry in self._entries:
            if entry[0] == step:
                entry[3] = float(t)
                if previous is not None and previous[4] is not None:
                    previous[4] = float(t)
                return True
            previous = entry
        return False

    def reset(self) -> None:
        """Forget every recorded action."""
        self._entries.clear()
        self._latest = -np.inf

    def credit(self, t_feedback: float) -> list[tuple[int, np.ndarray, int, float]]:
        """The (step, phi, action, weight) of every action with weight > 0 for feedback at t."""
        entries = list(self._entries)
        if self.rule == "uniform":
            on_screen = [(e[3], t_feedback if e[4] is None else e[4]) for e in entries]
            weights = uniform_credit(on_screen, t_feedback, self.min_react, self.max_react)
        else:
            # Actions that appeared after the feedback cannot have been judged by it.
            entries = [e for e in entries if e[3] <= t_feedback]
            weights = last_k_credit(len(entries), self.k)
        self._latest = max(self._latest, float(t_feedback))
        self._forget()
        return [
            (e[0], e[1], e[2], float(w)) for e, w in zip(entries, weights, strict=True) if w > 0
        ]

    def state_dict(self) -> dict[str, Any]:
        """The recorded actions, the latest time seen and ``retain`` (a live session sets it)."""
        return {
            "retain": self.retain,
            "latest": self._latest,
            "entries": [
                {"step": step, "phi": phi, "action": action, "start": start, "end": end}
                for step, phi, action, start, end in self._entries
            ],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the recorded actions of a saved window with the same rule."""
        retain = float(state["retain"])
        if retain < 0:
            raise ValueError(f"retain must be at least 0, got {retain}")
        fixed = self.rule == "last_k" and not retain
        entries = [
            [int(e["step"]), e["phi"], int(e["action"]), float(e["start"]), e["end"]]
            for e in state["entries"]
        ]
        for entry in entries:
            if not isinstance(entry[1], np.ndarray) or entry[1].ndim != 1:
                raise ValueError(f"credit entry of step {entry[0]} needs a 1-D phi array")
            if entry[4] is not None:
                entry[4] = float(entry[4])
        self.retain = retain
        self._entries = deque(entries, maxlen=self.k if fixed else None)
        self._latest = float(state["latest"])

    def _forget(self) -> None:
        entries = self._entries
        if entries.maxlen is not None:
            return  # the deque's maxlen keeps the last k
        horizon = self._latest - self.max_react - self.retain
        keep = self.k if self.rule == "last_k" else 0
        while len(entries) > keep and entries[0][4] is not None and entries[0][4] <= horizon:
            entries.popleft()
