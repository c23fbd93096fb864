"""Replaying a recorded episode: the condition's env run again from the episode's seed.

The database keeps what each step showed and did, not its picture. A replay resets a fresh env
with the episode's seed and executes the stored actions; every observation it reaches is
compared with the stored one, and only frames up to the first difference are ever rendered. A
replay that would show what the participant never saw (the env changed since, a step row is
missing) says where it stops being exact instead.

Frame ``k`` shows the state of step ``k`` with its planned-action overlay, as the participant
first saw it; the last frame, ``k = steps``, shows the state the last action led to (on screen
when the participant reset or finished; after a terminal step only the episode's end was).
"""

from __future__ import annotations

import io
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image
from sqlalchemy import select
from sqlalchemy.orm import Session

from envs import EnvSpec, env_spec_of, study_info
from envs.frames import frame_with_overlay
from server.analysis.data import interaction_label
from server.db.models import (
    Condition,
    Episode,
    Interaction,
    Participant,
    Step,
    Study,
    TrainingRun,
)
from server.live.agent_host import observation_list
from server.live.condition import run_env
from server.studies.service import condition_env

TOLERANCE = 1e-6
"""Largest difference between a re-executed and a stored observation that still counts as equal."""
FRAMES_KEPT = 256
"""Rendered frames a replay keeps, the latest used (a step back is then a cache hit)."""


@dataclass(frozen=True)
class RecordedStep:
    """One stored step of an episode."""

    index: int
    observation: tuple[float, ...]
    planned: int
    executed: int
    reward: float
    terminated: bool
    truncated: bool
    t_sent: float
    t_shown: float | None
    t_executed: float

    @property
    def on_screen(self) -> float:
        """When the step's frame was painted (server clock), else when it was sent."""
        return self.t_sent if self.t_shown is None else self.t_shown


@dataclass(frozen=True)
class RecordedInteraction:
    """One stored feedback, advice or veto of an episode."""

    id: int
    kind: str
    value: int | None
    action: int | None
    step: int
    t_server: float
    accepted: bool
    reason: str | None
    credited: tuple[tuple[int, float], ...]
    planned_after: int | None


@dataclass(frozen=True)
class Recording:
    """An episode as the database holds it, with its run, condition and participant."""

    episode_id: int
    run_id: int
    participant_id: int
    participant: str
    """The participant's anonymous code."""
    study: str
    condition: str
    env: EnvSpec
    phase: str
    """``familiarization`` or ``training``."""
    run: int
    runs: int
    index: int
    number: int
    episodes: int
    seed: int
    step_wait: float
    outcome: str | None
    ret: float
    success: bool | None
    counted: bool
    t_started: float | None
    steps: tuple[RecordedStep, ...]
    interactions: tuple[RecordedInteraction, ...]

    @property
    def finished(self) -> bool:
        """True once the episode has ended (its rows no longer change)."""
        return self.outcome is not None


def load_recording(session: Session, episode_id: int) -> Recording | None:
    """Episode ``episode_id`` with its steps and interactions (None: no such episode)."""
    row = session.execute(
        select(Episode, TrainingRun, Condition, Participant.code, Study.slug)
        .join(TrainingRun, TrainingRun.id == Episode.run_id)
        .join(Condition, Condition.id == TrainingRun.condition_id)
        .join(Participant, Participant.id == TrainingRun.participant_id)
        .join(Study, Study.id == Participant.study_id)
        .where(Episode.id == episode_id)
    ).first()
    if row is None:
        return None
    episode, run, condition, code, slug = row
    steps = session.scalars(select(Step).where(Step.episode_id == episode_id).order_by(Step.index))
    interactions = session.scalars(
        select(Interaction)
        .where(Interaction.episode_id == episode_id)
        .order_by(Interaction.t_server, Interaction.id)
    )
    return Recording(
        episode_id=episode.id,
        run_id=run.id,
        participant_id=run.participant_id,
        participant=code,
        study=slug,
        condition=condition.name,
        env=condition_env(condition),
        phase=run.kind,
        run=run.number,
        runs=condition.runs,
        index=episode.index,
        number=episode.number,
        episodes=1 if run.kind == "familiarization" else condition.episodes_per_run,
        seed=episode.seed,
        step_wait=condition.step_wait_ms / 1000.0,
        outcome=episode.outcome,
        ret=episode.ret,
        success=episode.success,
        counted=episode.counted,
        t_started=episode.t_started,
        steps=tuple(
            RecordedStep(
                index=s.index,
                observation=tuple(float(x) for x in s.observation),
                planned=s.planned,
                executed=s.executed,
                reward=s.reward,
                terminated=s.terminated,
                truncated=s.truncated,
                t_sent=s.t_sent,
                t_shown=s.t_shown,
                t_executed=s.t_executed,
            )
            for s in steps
        ),
        interactions=tuple(
            RecordedInteraction(
                id=i.id,
                kind=i.kind,
                value=i.value,
                action=i.action,
                step=i.step,
                t_server=i.t_server,
                accepted=i.accepted,
                reason=i.reason,
                credited=tuple((int(s), float(w)) for s, w in i.credited),
                planned_after=i.planned_after,
            )
            for i in interactions
        ),
    )


def replay_env(env: str | EnvSpec, familiarization: bool) -> Any:
    """A fresh env as the live session made it (the familiarization lifts the step limit)."""
    return run_env(env, familiarization)


@dataclass(frozen=True)
class Divergence:
    """Where a replay stops matching its recording."""

    step: int
    """The first frame that cannot be shown."""
    difference: float | None
    """The largest difference of the observation there (None: no observation to compare)."""
    reason: str


def observation_difference(reached: Any, stored: tuple[float, ...]) -> float:
    """The largest absolute difference between two observations (inf if their sizes differ)."""
    a = np.asarray(observation_list(reached))
    b = np.asarray(stored, dtype=np.float64)
    if a.shape != b.shape:
        return float("inf")
    return float(np.max(np.abs(a - b), initial=0.0))


NOT_DETERMINISTIC = (
    "; {env} does not retrace an episode from its seed and actions (it is not deterministic "
    "as made), so what it showed from there on cannot be re-rendered"
)


def re_execute(env: Any, seed: int, steps: tuple[RecordedStep, ...]) -> Divergence | None:
    """Run the stored actions from ``reset(seed)``; the first observation that differs, if any
    (a step stored without its observation, a picture, is taken as it comes)."""
    state, _ = env.reset(seed=seed)
    for k, step in enumerate(steps):
        if step.index != k:
            return Divergence(k, None, f"step {k} is missing from the recording")
        difference = observation_difference(state, step.observation) if step.observation else 0.0
        if not difference <= TOLERANCE:
            reason = f"the observation of step {k} differs by {difference:.3g}"
            if not env_spec_of(env).builtin:
                reason += NOT_DETERMINISTIC.format(env=env_spec_of(env).name)
            return Divergence(k, difference, reason)
        state, *_ = env.step(step.executed)
    return None


def png(rgb: np.ndarray) -> bytes:
    """An RGB frame as a PNG (fast compression: the frame is sent once, not stored)."""
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


class Replay:
    """A recording checked against a re-execution, and its frames rendered on demand.

    Rendering keeps one env at the last frame drawn, so playing forward costs one env step
    per frame; a step back restarts from the seed (cheap without rendering) unless the frame
    is still kept. Safe to use from several threads.
    """

    def __init__(self, recording: Recording) -> None:
        self.recording = recording
        familiarization = recording.phase == "familiarization"
        self._env = replay_env(recording.env, familiarization)
        self.divergence = re_execute(self._env, recording.seed, recording.steps)
        self.frames = len(recording.steps) + 1
        """Frames of the episode: one per stored step and the state after the last."""
        self.playable = self.frames if self.divergence is None else self.divergence.step
        """Frames that can be shown: all of them, or those before the first difference."""
        self._env.reset(seed=recording.seed)
        self._at = 0
        height, width = self._env.render().shape[:2]
        self.size = (width, height)
        self._lock = threading.Lock()
        self._kept: OrderedDict[int, bytes] = OrderedDict()

    @property
    def exact(self) -> bool:
        """True when every stored observation was reached again."""
        return self.divergence is None

    @property
    def checked(self) -> bool:
        """False when the steps were stored without their observations (pictures): the replay
        re-executes the seed and actions without proof that it retraces the episode."""
        return all(s.observation for s in self.recording.steps)

    def matches(self, recording: Recording) -> bool:
        """True when ``recording`` has the same steps (a running episode grows)."""
        return recording.steps == self.recording.steps and recording.env == self.recording.env

    def frame_png(self, k: int) -> bytes:
        """Frame ``k`` as a PNG with the planned action of its step drawn in."""
        if not 0 <= k < self.playable:
            raise IndexError(f"frame {k} is not among the {self.playable} frames to show")
        with self._lock:
            kept = self._kept.get(k)
            if kept is not None:
                self._kept.move_to_end(k)
                return kept
            steps = self.recording.steps
            if k < self._at:
                self._env.reset(seed=self.recording.seed)
                self._at = 0
            while self._at < k:
                self._env.step(steps[self._at].executed)
                self._at += 1
            planned = steps[k].planned if k < len(steps) else None
            data = png(frame_with_overlay(self._env, planned))
            self._kept[k] = data
            if len(self._kept) > FRAMES_KEPT:
                self._kept.popitem(last=False)
            return data


class Replays:
    """The replays built lately, by episode id (building one re-runs the whole episode)."""

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self._replays: OrderedDict[int, Replay] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, episode_id: int) -> Replay | None:
        """The kept replay of the episode, if any."""
        with self._lock:
            replay = self._replays.get(episode_id)
            if replay is not None:
                self._replays.move_to_end(episode_id)
            return replay

    def keep(self, replay: Replay) -> Replay:
        """Keep ``replay``, forgetting the least recently used beyond ``size``."""
        with self._lock:
            self._replays[replay.recording.episode_id] = replay
            self._replays.move_to_end(replay.recording.episode_id)
            while len(self._replays) > self.size:
                self._replays.popitem(last=False)
        return replay


# -- the timeline --------------------------------------------------------------------------------


def frame_starts(recording: Recording) -> list[float]:
    """When each frame went on screen (server clock), never earlier than the frame before."""
    steps = recording.steps
    starts = [s.on_screen for s in steps]
    if steps:
        starts.append(steps[-1].t_executed)
    else:
        starts.append(recording.t_started or 0.0)
    for k in range(1, len(starts)):
        starts[k] = max(starts[k], starts[k - 1])
    return starts


def timeline_end(recording: Recording, starts: list[float]) -> float:
    """When the last frame left the screen: a step later, or at the last interaction."""
    last = max((i.t_server for i in recording.interactions), default=starts[-1])
    return max(starts[-1] + recording.step_wait, last)


def frame_position(t: float, starts: list[float], end: float) -> float:
    """Server time ``t`` on the frame axis: frame k plus the fraction of its time on screen."""
    bounds = [*starts, end]
    if t <= bounds[0]:
        return 0.0
    for k in range(len(starts)):
        lo, hi = bounds[k], bounds[k + 1]
        if t < hi:
            return k + (t - lo) / (hi - lo)
    return float(len(starts)) - 1e-9 if t <= end else float(len(starts))


def timeline(recording: Recording, replay: Replay) -> dict[str, Any]:
    """The episode as the replay page plays it: frames, steps and marked interactions."""
    actions = study_info(recording.env).actions
    names = [a.name for a in actions]
    starts = frame_starts(recording)
    end = timeline_end(recording, starts)
    t0 = starts[0]
    ret = 0.0
    steps = []
    for step, start in zip(recording.steps, starts, strict=False):
        ret += step.reward
        steps.append(
            {
                "index": step.index,
                "t": start - t0,
                "t_shown": step.t_shown,
                "t_sent": step.t_sent,
                "t_executed": step.t_executed - t0,
                "planned": step.planned,
                "executed": step.executed,
                "planned_name": names[step.planned],
                "executed_name": names[step.executed],
                "reward": step.reward,
                "return": ret,
                "terminated": step.terminated,
                "truncated": step.truncated,
                "observation": list(step.observation),
            }
        )
    interactions = []
    for i in recording.interactions:
        position = frame_position(i.t_server, starts, end)
        interactions.append(
            {
                "id": i.id,
                "kind": i.kind,
                "value": i.value,
                "action": i.action,
                "action_name": None if i.action is None else names[i.action],
                "label": interaction_label(i.kind, i.value, i.action, names),
                "step": i.step,
                "t": i.t_server - t0,
                "t_server": i.t_server,
                "position": position,
                "frame": min(int(position), len(starts) - 1),
                "accepted": i.accepted,
                "reason": i.reason,
                "credited": [list(c) for c in i.credited],
                "planned_after": i.planned_after,
            }
        )
    r = recording
    divergence = replay.divergence
    return {
        "episode": {
            "id": r.episode_id,
            "run_id": r.run_id,
            "participant_id": r.participant_id,
            "participant": r.participant,
            "study": r.study,
            "condition": r.condition,
            "env": r.env.name,
            "phase": r.phase,
            "run": r.run,
            "runs": r.runs,
            "index": r.index,
            "number": r.number,
            "episodes": r.episodes,
            "seed": r.seed,
            "outcome": r.outcome,
            "return": r.ret,
            "success": r.success,
            "counted": r.counted,
            "finished": r.finished,
            "step_wait_ms": round(r.step_wait * 1000),
        },
        "actions": [{"name": a.name, "glyph": a.glyph, "label": a.label} for a in actions],
        "exact": replay.exact,
        "checked": replay.checked,
        "divergence": None
        if divergence is None
        else {
            "step": divergence.step,
            "difference": divergence.difference,
            "reason": divergence.reason,
        },
        "frames": {
            "count": replay.frames,
            "playable": replay.playable,
            "width": replay.size[0],
            "height": replay.size[1],
            "t": [s - t0 for s in starts],
            "url": f"/api/admin/episodes/{r.episode_id}/frames/{{k}}.png",
        },
        "duration": end - t0,
        "steps": steps,
        "interactions": interactions,
    }
