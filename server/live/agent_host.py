"""One live session's env, agent and episode, as a worker process holds them.

Everything heavy happens here, off the server's event loop: stepping the env, learning,
planning, rendering and PNG encoding. The host drives the one episode loop,
``agents.episode.Episode``, with the times the session passes in; it never reads a clock.
Results are plain dicts, lists and bytes, cheap to send through a pipe.
"""

from __future__ import annotations

import inspect
import io
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from PIL import Image

from agents.agent import FusionAgent
from agents.episode import Episode
from agents.registry import make_agent
from envs import env_class, make_env
from envs.frames import encode_png
from envs.teachers.base import Interaction


def baseline_png(env: Any) -> bytes:
    """Gymnasium's own ``render()`` and Pillow's PNG encoder at its default settings."""
    base = next(
        (c for c in type(env).__mro__[1:] if c.__module__.startswith("gymnasium.envs")), None
    )
    rgb = base.render(env) if base is not None else env.render()
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG")
    return buffer.getvalue()


PIPELINES = {"palette": encode_png, "baseline": baseline_png}
"""Frame encoders: the env's palette PNG, or the baseline pipeline the benchmark compares."""


@dataclass(frozen=True)
class HostSpec:
    """What a worker needs to host one run: env, agent (new or from a checkpoint), rules."""

    env: str
    algorithm: str
    overrides: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    episodes: int = 1
    kinds: tuple[str, ...] = ("feedback", "advice")
    interaction_limit: int | None = None
    veto: bool | None = None
    max_steps: int | None = None
    """A longer episode limit where the env takes one (the familiarization)."""
    checkpoint: bytes | None = None
    pipeline: str = "palette"


def observation_list(state: Any) -> list[float]:
    """A state as a flat list of floats, for JSON."""
    return np.asarray(state, dtype=np.float64).ravel().tolist()


RETAIN = 5.0
"""Seconds the credit window keeps steps beyond the reaction window: a key press is stamped up
to a round trip plus the display delay before the latest frame sent."""


class AgentHost:
    """A run in a worker: the env, the agent and the current ``Episode``."""

    def __init__(self, spec: HostSpec) -> None:
        self.spec = spec
        kwargs = {}
        if (
            spec.max_steps is not None
            and "max_steps" in inspect.signature(env_class(spec.env)).parameters
        ):
            kwargs["max_steps"] = spec.max_steps
        self.env = make_env(spec.env, **kwargs)
        if spec.checkpoint is not None:
            self.agent = FusionAgent.load(spec.checkpoint)
        else:
            self.agent = make_agent(
                spec.algorithm, self.env, spec.overrides, seed=spec.seed, episodes=spec.episodes
            )
        if self.agent.credit is not None:
            self.agent.credit = self.agent.credit.retaining(RETAIN)
        self.encode = PIPELINES[spec.pipeline]
        self.episode: Episode | None = None
        self._png = b""

    def _current(self) -> Episode:
        if self.episode is None:
            raise RuntimeError("no episode has been started")
        return self.episode

    def _frame(self, render: bool) -> dict[str, Any]:
        episode = self._current()
        if render:
            self._png = self.encode(self.env)
        planned = self.agent.planned
        return {
            "step": len(episode.steps),
            "planned": planned,
            "overlay": self.env.planned_overlay(planned).to_json(),
            "observation": observation_list(episode.view.state),
            "interactions_left": episode.interactions_left,
            "png": self._png,
        }

    def _summary(self) -> dict[str, Any]:
        episode = self._current()
        return {
            "outcome": episode.outcome,
            "ret": episode.ret,
            "steps": len(episode.steps),
            "success": episode.success,
            "counts": dict(episode.counts),
        }

    def shown(self, updates: list[tuple[int, float]]) -> None:
        """Put measured on-screen times of earlier steps into the credit window."""
        for step, t in updates:
            self._current().show(t, step=step)

    def start(self, seed: int, t: float, t_show: float) -> dict[str, Any]:
        """A new episode at ``t``, its first frame expected on screen at ``t_show``."""
        spec = self.spec
        self.episode = Episode(
            self.env,
            self.agent,
            kinds=spec.kinds,
            interaction_limit=spec.interaction_limit,
            veto=spec.veto,
        )
        self.episode.start(t, seed=seed)
        self.episode.show(t_show)
        return self._frame(render=True)

    def interact(
        self,
        shown: list[tuple[int, float]],
        kind: str,
        time: float,
        step: int,
        value: int | None = None,
        action: int | None = None,
    ) -> dict[str, Any]:
        """Apply one event; a changed plan of the current step comes with a new frame."""
        self.shown(shown)
        episode = self._current()
        before = self.agent.planned
        record = episode.interact(Interaction(kind, time, step, value=value, action=action))  # type: ignore[arg-type]
        result: dict[str, Any] = {
            "accepted": record.accepted,
            "reason": record.reason,
            "credited": [(int(s), float(w)) for s, w in record.credited],
            "planned": record.planned,
            "interactions_left": episode.interactions_left,
            "current": len(episode.steps),
        }
        if record.accepted and not episode.done and self.agent.planned != before:
            result["frame"] = self._frame(render=False)
        return result

    def advance(self, shown: list[tuple[int, float]], t: float, t_show: float) -> dict[str, Any]:
        """Execute the planned action at ``t``; the next frame, or the episode's end."""
        self.shown(shown)
        episode = self._current()
        record = episode.advance(t)
        step = {
            "index": record.step,
            "observation": observation_list(record.state),
            "planned": int(record.planned),
            "executed": int(record.executed),
            "reward": float(record.reward),
            "terminated": record.terminated,
            "truncated": record.truncated,
            "t_planned": record.t_planned,
            "t_executed": record.t_executed,
            "weights": {k: float(v) for k, v in record.weights.items()},
        }
        if episode.done:
            return {"step": step, "end": self._summary()}
        episode.show(t_show)
        return {"step": step, "frame": self._frame(render=True)}

    def reshow(self, t_show: float) -> dict[str, Any]:
        """The current step again (a page came back), on screen again from ``t_show``."""
        self._current().show(t_show)
        return self._frame(render=False)

    def abort(self, outcome: str) -> dict[str, Any]:
        """End the episode early (reset, finished, interrupted)."""
        self._current().abort(outcome)
        return self._summary()

    def save(self) -> bytes:
        """The agent's complete learning state, loadable without the server."""
        return self.agent.save()
