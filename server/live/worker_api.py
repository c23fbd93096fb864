"""What goes between a live session on the event loop and the worker process that hosts its run.

Every request and every answer is one of the frozen dataclasses below, so both sides read
fields, never keys of a dict or words of a message. ``RunHandle`` is the session's side: one
method per request, each sent at once (requests reach the worker in the order they were made)
and answered through a future. ``server.live.agent_host.AgentHost`` is the worker's side.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any, Protocol

from agents.refusal import Refusal
from server.live.condition import LiveCondition


class Worker(Protocol):
    """A worker process as the event loop reaches it (``server.live.workers.Worker``)."""

    def call(self, op: str, key: str, *args: Any) -> asyncio.Future[Any]:
        """Send request ``op`` of session ``key`` now; the future resolves with its answer."""
        ...


@dataclass(frozen=True)
class RunSpec:
    """What a worker needs to host one run: the condition, and where the run starts."""

    condition: LiveCondition
    seed: int = 0
    episodes: int = 1
    familiarization: bool = False
    checkpoint: bytes | None = None
    """The agent's saved state to continue from (None: a new agent)."""
    pipeline: str = "palette"
    queries_asked: int = 0
    """Preference queries the run asked before its checkpoint: a resumed run numbers its
    queries on from there and asks only what is left of its budget."""


@dataclass(frozen=True)
class Paint:
    """Step ``step`` was first on screen from server time ``t`` (a measured paint)."""

    step: int
    t: float


@dataclass(frozen=True)
class Frame:
    """A frame to send: the step on screen, the plan drawn over it, and the picture."""

    step: int
    planned: int | None
    overlay: dict[str, Any] | None
    """The env's own drawing of the plan; None: the page names the planned action."""
    observation: tuple[float, ...]
    interactions_left: int | None
    png: bytes


@dataclass(frozen=True)
class StepRow:
    """An executed step, as its database row stores it."""

    index: int
    observation: list[float]
    planned: int
    executed: int
    reward: float
    terminated: bool
    truncated: bool
    t_planned: float
    t_executed: float
    weights: dict[str, float]


@dataclass(frozen=True)
class EpisodeSummary:
    """How an episode ended, and the events it took."""

    outcome: str
    ret: float
    steps: int
    success: bool | None
    counts: dict[str, int]


@dataclass(frozen=True)
class Advanced:
    """The answer to ``advance``: the executed step, then the next frame or the episode's end."""

    step: StepRow
    frame: Frame | None = None
    end: EpisodeSummary | None = None


@dataclass(frozen=True)
class Event:
    """A participant's event on the server's clock, at the step it refers to."""

    kind: str
    time: float
    step: int
    value: int | None = None
    action: int | None = None
    late: bool = False
    """Pressed while the episode's last step was on screen, arriving after its end."""
    sent_up_to: int | None = None
    """The newest step whose frame had been sent when the event arrived: a later step (its
    frame still on its way from the worker) cannot have been on screen at the press."""


@dataclass(frozen=True)
class EventResult:
    """What the episode made of an event: taken (with its credit) or refused (and why)."""

    accepted: bool
    refusal: Refusal | None
    reason: str | None
    credited: tuple[tuple[int, float], ...]
    planned: int | None
    interactions_left: int | None
    current: int
    """The step on screen when the event was applied."""
    frame: Frame | None = None
    """The current step again with its new plan, when the event changed the plan."""


@dataclass(frozen=True)
class QueryAnswer:
    """What the run made of a preference answer: taken (and r̂ trained) or refused."""

    accepted: bool
    refusal: Refusal | None
    reason: str | None
    loss: float | None = None
    """The reward model's loss after the update it ran on the answer."""


class RunHandle:
    """A session's run on its worker: one method per request, each answered by a future."""

    def __init__(self, worker: Worker, key: str) -> None:
        self.worker = worker
        self.key = key

    def _call(self, op: str, *args: Any) -> asyncio.Future[Any]:
        return self.worker.call(op, self.key, *args)

    def open(self, spec: RunSpec) -> asyncio.Future[None]:
        """Build the run's env and agent (new, or from the checkpoint)."""
        return self._call("open", spec)

    def start(
        self, seed: int, t: float, t_show: float, index: int | None = None
    ) -> asyncio.Future[Frame]:
        """A new episode at ``t`` (the run's ``index``-th); its first frame is expected on
        screen at ``t_show``."""
        return self._call("start", seed, t, t_show, index)

    def ask(self) -> asyncio.Future[list[dict[str, Any]]]:
        """The preference queries due after the episode that ended (described)."""
        return self._call("ask")

    def answer(self, query: int, answer: str) -> asyncio.Future[QueryAnswer]:
        """A participant's answer to a preference query; r̂ is trained on it."""
        return self._call("answer", query, answer)

    def withdraw(self) -> asyncio.Future[list[int]]:
        """The queries still waiting are withdrawn (the run ends)."""
        return self._call("withdraw")

    def interact(self, paints: list[Paint], event: Event) -> asyncio.Future[EventResult]:
        """Put measured paints into the credit window, then apply ``event``."""
        return self._call("interact", paints, event)

    def advance(self, paints: list[Paint], t: float, t_show: float) -> asyncio.Future[Advanced]:
        """Execute the planned action at ``t``; the next frame is expected at ``t_show``."""
        return self._call("advance", paints, t, t_show)

    def reshow(self, t_show: float) -> asyncio.Future[Frame]:
        """The current step again (a page came back), on screen again from ``t_show``."""
        return self._call("reshow", t_show)

    def abort(self, outcome: str) -> asyncio.Future[EpisodeSummary]:
        """End the episode early (reset, finished)."""
        return self._call("abort", outcome)

    def summary(self) -> asyncio.Future[EpisodeSummary]:
        """The episode as it stands, late events included."""
        return self._call("summary")

    def save(self) -> asyncio.Future[bytes]:
        """The agent's learning state, as a checkpoint."""
        return self._call("save")
