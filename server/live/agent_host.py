"""One live session's env, agent and episode, as a worker process holds them.

Everything heavy happens here, off the server's event loop: stepping the env, learning,
planning, rendering and PNG encoding. The host drives the one episode loop,
``agents.episode.Episode``, with the times the session passes in; it never reads a clock.
Requests and answers are the dataclasses of ``server.live.worker_api``.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from PIL import Image

from agents.agent import FusionAgent
from agents.episode import Episode
from agents.refusal import Refusal
from agents.registry import make_agent
from envs.frames import FrameEncoder, planned_overlay
from envs.teachers.base import Interaction
from server.live.condition import run_env
from server.live.worker_api import (
    Advanced,
    EpisodeSummary,
    Event,
    EventResult,
    Frame,
    Paint,
    QueryAnswer,
    RunSpec,
    StepRow,
)


def baseline_png(env: Any) -> bytes:
    """Gymnasium's own ``render()`` and Pillow's PNG encoder at its default settings."""
    base = next(
        (c for c in type(env).__mro__[1:] if c.__module__.startswith("gymnasium.envs")), None
    )
    rgb = base.render(env) if base is not None else env.render()
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG")
    return buffer.getvalue()


PIPELINES: dict[str, Callable[[], Callable[[Any], bytes]]] = {
    "palette": FrameEncoder,
    "baseline": lambda: baseline_png,
}
"""Frame encoders, one made per run: the env's palette PNG compressing only the bands of the
picture that changed, or the baseline pipeline the benchmark compares."""


def observation_list(state: Any) -> list[float]:
    """A state as a flat list of floats, for JSON."""
    return np.asarray(state, dtype=np.float64).ravel().tolist()


STORED_VALUES = 4096
"""The most values an observation may have to be sent with its frame and stored with its step.
Larger ones are pictures (an Atari screen has 100 800 values): they are stored as ``[]``, and a
replay or the Minari export recovers them by re-executing the episode from its seed and actions."""


def stored_observation(state: Any) -> list[float]:
    """A state as its frame header and its step's row hold it (``[]`` for a picture)."""
    return [] if np.size(state) > STORED_VALUES else observation_list(state)


RETAIN = 5.0
"""Seconds the credit window keeps steps beyond the reaction window: a key press is stamped up
to a round trip plus the display delay before the latest frame sent."""


class AgentHost:
    """A run in a worker: the env, the agent and the current ``Episode``."""

    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        c = spec.condition
        self.env = run_env(c.env, spec.familiarization)
        if spec.checkpoint is not None:
            self.agent = FusionAgent.load(spec.checkpoint)
        else:
            self.agent = make_agent(
                c.algorithm, self.env, c.hyperparameters, seed=spec.seed, episodes=spec.episodes
            )
        if self.agent.credit is not None:
            self.agent.credit = self.agent.credit.retaining(RETAIN)
        self.encode = PIPELINES[spec.pipeline]()
        self.episode: Episode | None = None
        self._png = b""
        from agents.preferences.queries import QuerySource  # torch: the worker's import only

        self.queries: QuerySource | None = (
            None
            if spec.familiarization or not spec.condition.takes("preference")
            else QuerySource.for_agent(self.agent, seed=spec.seed)
        )
        """The run's preference queries (None: the condition asks none). Its recent clips
        and pending queries are not in the checkpoint (the answers are, in the reward model):
        a resumed run draws its clips from the episodes played after it resumed, and the
        queries still open before are not taken any more (``unknown_query``)."""
        if self.queries is not None and spec.queries_asked:
            # The ids go on after those asked before the checkpoint (they are unique in a run),
            # and the budget counts them.
            source, asked = self.queries, spec.queries_asked
            source._next_id = asked
            if source.settings.budget is not None:
                budget = max(source.settings.budget - asked, 0)
                source.settings = replace(source.settings, budget=budget)
        self.index: int | None = None
        self._recorded = False

    def _current(self) -> Episode:
        if self.episode is None:
            raise RuntimeError("no episode has been started")
        return self.episode

    def _frame(self, render: bool) -> Frame:
        episode = self._current()
        if render:
            self._png = self.encode(self.env)
        planned = self.agent.planned
        overlay = planned_overlay(self.env, planned)
        return Frame(
            step=len(episode.steps),
            planned=planned,
            overlay=None if overlay is None else overlay.to_json(),
            observation=tuple(stored_observation(episode.view.state)),
            interactions_left=episode.interactions_left,
            png=self._png,
        )

    def summary(self) -> EpisodeSummary:
        """The episode as it stands (its end, once over), late events included."""
        episode = self._current()
        return EpisodeSummary(
            outcome=episode.outcome or "running",
            ret=episode.ret,
            steps=len(episode.steps),
            success=episode.success,
            counts=dict(episode.counts),
        )

    def shown(self, paints: list[Paint]) -> None:
        """Put measured on-screen times of earlier steps into the credit window."""
        episode = self._current()
        for paint in paints:
            episode.show(paint.t, step=paint.step)

    def start(self, seed: int, t: float, t_show: float, index: int | None = None) -> Frame:
        """A new episode at ``t`` (the run's ``index``-th, counted from 0), its first frame
        expected on screen at ``t_show``."""
        c = self.spec.condition
        self.index, self._recorded = index, False
        self.episode = Episode(
            self.env,
            self.agent,
            kinds=tuple(k for k in c.kinds if k in ("feedback", "advice")),
            interaction_limit=c.interaction_limit,
            veto=c.veto,
        )
        self.episode.start(t, seed=seed)
        self.episode.show(t_show)
        return self._frame(render=True)

    def interact(self, paints: list[Paint], event: Event) -> EventResult:
        """Apply one event; a changed plan of the current step comes with a new frame."""
        episode = self._current()
        if event.sent_up_to is not None:
            # Steps executed after the event arrived start no earlier than the press.
            unsent = range(event.sent_up_to + 1, len(episode.steps) + 1)
            paints = [*paints, *(Paint(step, event.time) for step in unsent)]
        self.shown(paints)
        before = self.agent.planned
        interaction = Interaction(
            event.kind,  # type: ignore[arg-type]
            event.time,
            event.step,
            value=event.value,
            action=event.action,
        )
        record = episode.interact(interaction, late=event.late)
        replanned = record.accepted and not episode.done and self.agent.planned != before
        return EventResult(
            accepted=record.accepted,
            refusal=record.refusal,
            reason=record.reason,
            credited=tuple((int(s), float(w)) for s, w in record.credited),
            planned=record.planned,
            interactions_left=episode.interactions_left,
            current=len(episode.steps),
            frame=self._frame(render=False) if replanned else None,
        )

    def advance(self, paints: list[Paint], t: float, t_show: float) -> Advanced:
        """Execute the planned action at ``t``; the next frame, or the episode's end."""
        self.shown(paints)
        episode = self._current()
        record = episode.advance(t)
        step = StepRow(
            index=record.step,
            observation=stored_observation(record.state),
            planned=int(record.planned),
            executed=int(record.executed),
            reward=float(record.reward),
            terminated=record.terminated,
            truncated=record.truncated,
            t_planned=record.t_planned,
            t_executed=record.t_executed,
            weights={k: float(v) for k, v in record.weights.items()},
        )
        if episode.done:
            self._record()
            return Advanced(step=step, end=self.summary())
        episode.show(t_show)
        return Advanced(step=step, frame=self._frame(render=True))

    def reshow(self, t_show: float) -> Frame:
        """The current step again (a page came back), on screen again from ``t_show``."""
        self._current().show(t_show)
        return self._frame(render=False)

    def abort(self, outcome: str) -> EpisodeSummary:
        """End the episode early (reset, finished, interrupted)."""
        self._current().abort(outcome)
        self._record()
        return self.summary()

    def _record(self) -> None:
        """The episode that ended gives the query source its clips (once)."""
        episode = self._current()
        if self.queries is None or self.index is None or self._recorded or not episode.steps:
            return
        self._recorded = True
        self.queries.record(self.index, episode)

    def ask(self) -> list[dict[str, Any]]:
        """The preference queries to show after the episode that ended (none when not due)."""
        if self.queries is None or self.index is None or not self._recorded:
            return []
        if not self.queries.due(self.index):
            return []
        return [query.describe() for query in self.queries.next_queries()]

    def answer(self, query: int, answer: str) -> QueryAnswer:
        """Take the answer to query ``query`` and train r̂ on it at once (between steps, as
        every update); refused for a query that is unknown or answered already."""
        source = self.queries
        if source is None:
            return QueryAnswer(False, Refusal.WRONG_KIND, "this run asks no preference queries")
        answered = {c.query.id for c in source.log.answered}
        if query in answered:
            return QueryAnswer(False, Refusal.ANSWERED, f"query {query} was answered before")
        try:
            source.answer(query, answer)
        except ValueError:
            return QueryAnswer(False, Refusal.UNKNOWN_QUERY, f"query {query} was never asked")
        loss = source.update() if source.needs_update else float("nan")
        return QueryAnswer(True, None, None, loss=None if np.isnan(loss) else float(loss))

    def withdraw(self) -> list[int]:
        """Withdraw every query still waiting (the run ends); returns their ids."""
        if self.queries is None:
            return []
        ids = list(self.queries.pending)
        for query in ids:
            self.queries.withdraw(query)
        return ids

    def save(self) -> bytes:
        """The agent's complete learning state, loadable without the server."""
        return self.agent.save()
