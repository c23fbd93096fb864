"""The condition a live session trains, described once, as frozen plain values.

``LiveCondition`` is built from the study's database row when a page connects
(:func:`live_condition`) and is then the one answer to every question about the condition: which
kinds of event the participant may send (the veto included where it is on), the pace, the
limits, the familiarization's episode length, the env and the agent's settings. The session,
the worker that hosts the run, the episode it drives, the welcome message, the monitor and the
replay all read it; none of them decides these again. It is plain data, so it crosses the pipe
to a worker process as it is.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from envs import EnvSpec, env_class, resolve_env
from envs.study import ActionInfo
from server.studies.service import (
    condition_env,
    condition_kinds,
    condition_playout_ms,
    condition_veto,
)
from server.studies.spec import interaction_kinds

if TYPE_CHECKING:
    import gymnasium as gym

    from server.db.models import Condition

FAMILIARIZATION_MAX_STEPS = 100_000
"""The familiarization ends at the goal or when the participant has understood, not at the
env's usual step limit (where the env lets its limit be raised)."""


@dataclass(frozen=True)
class LiveCondition:
    """One condition of a study, as its live sessions train it."""

    id: int
    position: int
    name: str
    env: EnvSpec
    """The env reference: one of the four, or any gymnasium env with its kwargs and study
    fields."""
    algorithm: str
    hyperparameters: dict[str, Any]
    kinds: tuple[str, ...]
    """What the participant may send: feedback, advice, and veto where it is on."""
    veto: bool
    step_wait: float
    """Seconds between two executed actions."""
    interaction_limit: int | None
    episodes: int
    runs: int
    familiarization: bool
    resettable: bool
    stoppable: bool
    countdown: float
    title: dict[str, str]
    actions: tuple[ActionInfo, ...]
    feedback_keys: dict[str, tuple[str, ...]]
    has_success: bool
    playout_max_ms: int | None = None
    """The most the page's playout buffer delays a frame, ms; None: the buffer is off."""
    pause_when_hidden: bool = False
    """The study's ``pause_when_hidden``: the steps wait while the page says it is hidden."""

    @classmethod
    def of(
        cls,
        env: str | EnvSpec,
        algorithm: str,
        interaction: str = "both",
        hyperparameters: dict[str, Any] | None = None,
        **fields: Any,
    ) -> LiveCondition:
        """A condition of ``env`` with the env's defaults, not stored in any study (for tests,
        benchmarks and tools); ``fields`` override any default."""
        env = resolve_env(env)
        info = env.study
        veto = fields.pop("veto", info.veto)
        values: dict[str, Any] = {
            "id": 0,
            "position": 0,
            "name": algorithm,
            "env": env,
            "algorithm": algorithm,
            "hyperparameters": dict(hyperparameters or {}),
            "kinds": interaction_kinds(interaction) + (("veto",) if veto else ()),
            "veto": veto,
            "step_wait": info.step_wait_ms / 1000.0,
            "interaction_limit": info.interaction_limit,
            "episodes": 1,
            "runs": 1,
            "familiarization": False,
            "resettable": False,
            "stoppable": False,
            "countdown": 0.0,
            "title": dict(info.title),
            "actions": info.actions,
            "feedback_keys": dict(info.feedback_keys),
            "has_success": info.has_success,
        }
        values.update(fields)
        return cls(**values)

    def faster(self, speed: float) -> LiveCondition:
        """The condition at ``speed`` times its pace: a pilot participant's (steps, countdown
        and the page's playout delay shortened alike)."""
        if speed == 1:
            return self
        playout = None if self.playout_max_ms is None else round(self.playout_max_ms / speed)
        return replace(
            self,
            step_wait=self.step_wait / speed,
            countdown=self.countdown / speed,
            playout_max_ms=playout,
        )

    def takes(self, kind: str) -> bool:
        """True when the participant may send events of ``kind`` in this condition."""
        return kind in self.kinds

    def may_end(self, control: str, familiarization: bool) -> bool:
        """True when the page may ``reset`` the episode or ``finish`` the run now."""
        if control == "reset":
            return self.resettable
        return self.stoppable or familiarization

    def understood(self, outcome: str, success: bool | None) -> bool:
        """True when a familiarization episode ends the familiarization: the participant
        finished it, or the episode reached the goal."""
        reached = bool(success) if self.has_success else outcome == "terminated"
        return outcome == "finished" or reached

    def action_names(self) -> str:
        """The actions as a refusal lists them: ``0 (left), 1 (none), ...``."""
        return ", ".join(f"{i} ({a.name})" for i, a in enumerate(self.actions))


def run_env(env: str | EnvSpec, familiarization: bool) -> gym.Env:
    """A fresh env as a run plays it: the familiarization lifts the step limit where the env
    takes one (a gymnasium env's own time limit, if it has one, stays)."""
    env = resolve_env(env)
    kwargs = {}
    if familiarization and (
        not env.builtin or "max_steps" in inspect.signature(env_class(env.env)).parameters
    ):
        kwargs["max_steps"] = FAMILIARIZATION_MAX_STEPS
    return env.make(**kwargs)


def live_condition(row: Condition) -> LiveCondition:
    """The live description of a condition's database row."""
    env = condition_env(row)
    info = env.study
    return LiveCondition(
        id=row.id,
        position=row.position,
        name=row.name,
        env=env,
        algorithm=row.algorithm,
        hyperparameters=dict(row.hyperparameters),
        kinds=condition_kinds(row),
        veto=condition_veto(row),
        step_wait=row.step_wait_ms / 1000.0,
        interaction_limit=row.interaction_limit,
        episodes=row.episodes_per_run,
        runs=row.runs,
        familiarization=row.familiarization,
        resettable=row.resettable,
        stoppable=row.stoppable,
        countdown=row.countdown_s,
        title=dict(info.title),
        actions=info.actions,
        feedback_keys=dict(info.feedback_keys),
        has_success=info.has_success,
        playout_max_ms=condition_playout_ms(row),
        pause_when_hidden=row.study.pause_when_hidden,
    )
