"""One episode loop for both teachers: the simulator's oracle and the live participant.

``Episode`` holds an env and an agent and moves one step at a time; it never reads a clock. The
driver owns time and the teacher: the simulator calls it with a virtual clock and an oracle
(:func:`run_episode`), the live server with the monotonic clock and a participant's events.

Per step the driver calls ``show(t)`` when the planned action appears on screen, ``interact``
for each event in time order, and ``advance(t)`` when the step's time is up.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from agents.agent import FusionAgent
from agents.refusal import Refusal
from envs.teachers.base import Interaction, StepView, Teacher


@dataclass
class StepRecord:
    """What happened at one step: state, planned and executed action, reward, times."""

    step: int
    state: Any
    planned: int
    """The action first planned for this state (advice or a veto may have changed it)."""
    executed: int
    reward: float
    terminated: bool
    truncated: bool
    t_planned: float
    t_shown: float | None
    t_executed: float
    weights: dict[str, float] = field(default_factory=dict)


@dataclass
class InteractionRecord:
    """An interaction as the episode took it: accepted or refused (and why), credited steps."""

    interaction: Interaction
    accepted: bool
    reason: str | None = None
    refusal: Refusal | None = None
    late: bool = False
    """Taken after the episode ended: pressed while its last step was on screen."""
    credited: list[tuple[int, float]] = field(default_factory=list)
    planned: int | None = None
    """The planned action after the interaction (advice and vetoes replan)."""


class Episode:
    """One episode of ``agent`` in ``env``, moved on by a driver that owns the clock."""

    def __init__(
        self,
        env: gym.Env,
        agent: FusionAgent,
        kinds: tuple[str, ...] = ("feedback", "advice"),
        interaction_limit: int | None = None,
        veto: bool | None = None,
    ) -> None:
        self.env = env
        self.agent = agent
        study = getattr(env.unwrapped, "study", None)
        self.kinds = tuple(kinds) + (("veto",) if (study.veto if veto is None else veto) else ())
        self.interaction_limit = interaction_limit
        self.steps: list[StepRecord] = []
        self.interactions: list[InteractionRecord] = []
        self.counts: dict[str, int] = {"feedback": 0, "advice": 0, "veto": 0, "refused": 0}
        self.ret = 0.0
        self.done = False
        self.info: dict[str, Any] = {}
        self.outcome: str | None = None

    # -- the driver's calls ------------------------------------------------------------------

    def start(self, t: float, seed: int | None = None) -> StepView:
        """Reset the env (seeded if given) and plan the first action at time ``t``."""
        state, self.info = self.env.reset(seed=seed)
        self._state = state
        self._planned_first = self.agent.begin_episode(state)
        self._t_planned = t
        self._t_shown: float | None = None
        self._states = [state]
        return self.view

    @property
    def view(self) -> StepView:
        """The current step as a teacher or a page sees it."""
        return StepView(
            step=len(self.steps),
            state=self._state,
            planned_action=self.agent.planned,
            time=self._t_shown if self._t_shown is not None else self._t_planned,
        )

    @property
    def interactions_left(self) -> int | None:
        """Interactions still allowed in this episode (None: unlimited)."""
        if self.interaction_limit is None:
            return None
        used = self.counts["feedback"] + self.counts["advice"] + self.counts["veto"]
        return max(0, self.interaction_limit - used)

    def show(self, t: float, step: int | None = None) -> None:
        """The planned action of the current step appeared on screen at ``t``.

        With ``step``: the measured time at which that step (current or earlier) was first on
        screen, e.g. a browser's paint report arriving a round trip after the prediction; it
        replaces the predicted time in the credit window.
        """
        if step is not None:
            if self.agent.credit is not None:
                self.agent.credit.revise(step, t)
            return
        if self.done:
            return
        if self._t_shown is None:
            self._t_shown = t
        self.agent.shown(t)

    def interact(self, interaction: Interaction, late: bool = False) -> InteractionRecord:
        """Apply one teacher event, or refuse it with a reason; nothing changes when refused.

        ``late``: the driver vouches that the event was pressed while the episode's last step
        was on screen, though it arrives after the end; feedback is then credited and advice
        learned for the steps that were shown (a veto of an executed step is refused).
        """
        refused = self._refusal(interaction, late)
        if refused is not None:
            code, reason = refused
            self.counts["refused"] += 1
            record = InteractionRecord(
                interaction, False, reason, code, late, planned=self.agent.planned
            )
            self.interactions.append(record)
            return record
        credited: list[tuple[int, float]] = []
        current = interaction.step == len(self.steps) and not self.done
        if interaction.kind == "feedback":
            credited = self.agent.feedback(float(interaction.value), interaction.time).steps
        elif interaction.kind == "advice":
            state = None if current else self._states[interaction.step]
            self.agent.advice(interaction.action, interaction.time, state=state)
            if current:
                self.agent.shown(interaction.time)
        else:
            self.agent.veto(interaction.time)
            self.agent.shown(interaction.time)
        self.counts[interaction.kind] += 1
        record = InteractionRecord(
            interaction, True, None, None, late, credited, self.agent.planned
        )
        self.interactions.append(record)
        return record

    def _refusal(self, ev: Interaction, late: bool) -> tuple[Refusal, str] | None:
        last = len(self.steps) - 1 if self.done else len(self.steps)
        if self.done and not (late and self.steps):
            return Refusal.NOT_RUNNING, "the episode is over"
        if ev.kind not in self.kinds:
            takes = " and ".join(self.kinds) or "no interaction"
            return Refusal.WRONG_KIND, f"this condition takes {takes}"
        if self.interactions_left == 0:
            limit = self.interaction_limit
            return (
                Refusal.INTERACTION_LIMIT,
                f"the interaction limit of {limit} per episode is reached",
            )
        if ev.step > last or ev.step < 0:
            return Refusal.FUTURE_STEP, f"step {ev.step} has not happened yet (current step {last})"
        if ev.kind == "advice" and not 0 <= ev.action < self.agent.n_actions:
            n = self.agent.n_actions
            return Refusal.BAD_ACTION, f"action {ev.action} is not one of the {n} actions"
        if ev.kind == "veto" and (self.done or ev.step != len(self.steps)):
            return Refusal.STALE_STEP, "only the planned step can be vetoed"
        return None

    def advance(self, t: float) -> StepRecord:
        """Execute the planned action at ``t``; the agent learns and plans the next step."""
        if self.done:
            raise RuntimeError("advance() on a finished episode")
        action = self.agent.planned
        weights = dict(self.agent.last_weights)
        state = self._state
        next_state, reward, terminated, truncated, info = self.env.step(action)
        self.info = info
        self.ret += float(reward)
        record = StepRecord(
            step=len(self.steps),
            state=state,
            planned=self._planned_first,
            executed=action,
            reward=float(reward),
            terminated=bool(terminated),
            truncated=bool(truncated),
            t_planned=self._t_planned,
            t_shown=self._t_shown,
            t_executed=t,
            weights=weights,
        )
        self.steps.append(record)
        planned = self.agent.step(float(reward), next_state, terminated, truncated, t)
        self._state = next_state
        self._states.append(next_state)
        self._t_planned, self._t_shown = t, None
        if planned is None:
            self._finish("terminated" if terminated else "truncated")
        else:
            self._planned_first = planned
        return record

    def abort(self, outcome: str = "reset") -> None:
        """End the episode early (a participant's reset, or the training finished early)."""
        if not self.done:
            self._finish(outcome)

    def _finish(self, outcome: str) -> None:
        self.done = True
        self.outcome = outcome
        self.agent.end_episode()

    @property
    def success(self) -> bool | None:
        """Whether the episode succeeded, for envs that say so."""
        study = getattr(self.env.unwrapped, "study", None)
        if study is None or not study.has_success or not self.done:
            return None
        return bool(self.info.get("success", False))


def run_episode(
    episode: Episode,
    teacher: Teacher | None,
    step_wait: float,
    t0: float = 0.0,
    seed: int | None = None,
    watch: Callable[[Episode], None] | None = None,
) -> float:
    """Drive ``episode`` on a virtual clock with a simulated teacher; returns the end time.

    Each step is on screen for ``step_wait`` seconds. Events the teacher makes are delivered in
    time order; one that falls after the step's end waits for the step it falls in, and events
    still waiting when the episode ends are dropped (the participant pressed too late).
    ``watch`` is called once per step after the step is shown and its events applied (for
    recordings).
    """
    episode.start(t0, seed=seed)
    t = t0
    pending: list[tuple[float, int, Interaction]] = []
    seq = 0
    while not episode.done:
        episode.show(t)
        if teacher is not None:
            for ev in teacher.react(episode.env, episode.view):
                heapq.heappush(pending, (ev.time, seq, ev))
                seq += 1
        t_next = t + step_wait
        while pending and pending[0][0] < t_next:
            episode.interact(heapq.heappop(pending)[2])
        if watch is not None:
            watch(episode)
        episode.advance(t_next)
        t = t_next
    return t
