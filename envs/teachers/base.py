"""The one interface of every teacher: timestamped interaction events.

An oracle, the human-like teacher model and a participant's browser all produce the same
``Interaction`` records, so the agents and the episode loop never know who is teaching.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol

InteractionKind = Literal["feedback", "advice", "veto"]
KINDS: tuple[InteractionKind, ...] = ("feedback", "advice", "veto")

Draw = Literal["step", "kind"]
"""How a simulated teacher of several kinds decides to speak at a step: ``"step"``, one draw
with probability p, then one of its kinds at random (so a step gets at most one interaction and
p is the rate of interaction whatever the kinds); ``"kind"``, one draw per kind (each kind at
rate p, both together in p² of the steps). With one kind both are the same."""
DRAWS: tuple[Draw, ...] = ("step", "kind")


@dataclass(frozen=True)
class Interaction:
    """One act of a teacher: feedback (good/bad), advice of an action, or a veto of the step."""

    kind: InteractionKind
    time: float
    """When the teacher acted, in seconds on the caller's timeline (virtual or monotonic)."""
    step: int
    """The step of the episode it refers to (the state the teacher was judging)."""
    value: int | None = None
    """Feedback: +1 (good) or -1 (bad)."""
    action: int | None = None
    """Advice: the advised action."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown interaction kind {self.kind!r}; expected one of {KINDS}")
        if self.kind == "feedback" and self.value not in (1, -1):
            raise ValueError(f"feedback needs value +1 or -1, got {self.value!r}")
        if self.kind == "advice" and (self.action is None or self.action < 0):
            raise ValueError(f"advice needs an action index, got {self.action!r}")


@dataclass(frozen=True)
class StepView:
    """What a teacher sees of one step: the state shown, the action the agent plans in it, when."""

    step: int
    state: Any
    planned_action: int
    time: float
    """When this state and planned action appeared on screen."""


class Oracle(Protocol):
    """The thesis's simulated teacher for one environment: right answers, given on request."""

    def feedback(self, env: Any, state: Any, action: int) -> int:
        """+1 if ``action`` in ``state`` is good by the oracle's rule, else -1."""
        ...

    def advice(self, env: Any, state: Any) -> int:
        """The action the oracle prescribes in ``state``."""
        ...


class Teacher(Protocol):
    """Anything that watches an episode and answers with interaction events."""

    def begin_run(self, seed: int | None) -> None:
        """A new training run starts; reseed everything random."""
        ...

    def begin_episode(self, episode: int) -> None:
        """Episode ``episode`` (counted from 0 within the run) starts."""
        ...

    def react(self, env: Any, view: StepView) -> list[Interaction]:
        """The interactions this step provokes; their times may lie after ``view.time``."""
        ...
