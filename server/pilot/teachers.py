"""The simulated teachers as participants at a training page: what they press on each frame.

``oracle``: the thesis's oracle (sim_client's ``OracleBehaviour``) at its default rate and a
human's reaction time; ``human-like``: the human-like teacher model (reaction delays, errors,
fatigue, drift, a budget) driving the page through the same interface.
"""

from __future__ import annotations

from typing import Any

from envs import EnvSpec, make_env
from envs.teachers import make_oracle
from envs.teachers.base import StepView
from envs.teachers.oracle_teacher import base_probability, make_teacher
from server.live.sim_client import Behaviour, OracleBehaviour, Paint, SimulatedPage
from server.pilot.service import PilotTeaching

TEACHERS = ("oracle", "human-like")
ORACLE_REACTION = (0.3, 0.8)
"""Seconds after a paint the oracle presses: a person's reaction, not an instant."""


class TeacherBehaviour:
    """A ``Teacher`` (``react(env, StepView)``) driving a page: each new step painted is shown
    to it once, and each interaction it makes is pressed at its own time after the paint."""

    def __init__(self, teacher: Any, env: EnvSpec, seed: int) -> None:
        self.teacher = teacher
        self.env = make_env(env)
        self.seed = seed
        self._run: tuple[str, int] | None = None
        self._episode: int | None = None
        self._step: tuple[int, int] | None = None

    def react(self, page: SimulatedPage, paint: Paint) -> list[tuple[float, dict[str, Any]]]:
        """The teacher's presses for this frame, unless it shows a step it has seen."""
        header = paint.header
        if header.get("planned") is None:
            return []
        run = (str(header["phase"]), int(header["run"]))
        if run != self._run:
            self._run, self._episode = run, None
            self.teacher.begin_run(self.seed * 1000 + run[1] + (500 if run[0] == "training" else 0))
        episode = int(header["episode"])
        if episode != self._episode:
            self._episode = episode
            self.teacher.begin_episode(episode - 1)
        if (episode, paint.step) == self._step:
            return []  # the same step again, after advice or a veto: already judged
        self._step = (episode, paint.step)
        view = StepView(paint.step, header["observation"], int(header["planned"]), paint.t)
        presses = []
        for event in self.teacher.react(self.env, view):
            if event.kind == "feedback":
                fields = {"type": "feedback", "value": int(event.value or 0)}
            elif event.kind == "advice":
                fields = {"type": "advice", "action": int(event.action or 0)}
            else:
                fields = {"type": "veto"}
            presses.append((max(0.0, event.time - paint.t), fields))
        return presses


def make_behaviour(
    teacher: str, teaching: PilotTeaching, kinds: tuple[str, ...], seed: int
) -> Behaviour:
    """The behaviour of simulated teacher ``teacher`` (one of ``TEACHERS``) giving ``kinds`` in
    the condition ``teaching`` describes: its env as the server makes it, its oracle."""
    env = teaching.env
    oracle = make_oracle(teaching.oracle, teaching.oracle_actions, field="oracle")
    kinds = tuple(k for k in kinds if k in ("feedback", "advice"))
    if teacher not in TEACHERS:
        raise ValueError(f"teacher: unknown teacher {teacher!r}; known: {', '.join(TEACHERS)}")
    if not kinds:
        return Watching()
    if teacher == "oracle":
        probability = base_probability(oracle, None)
        return OracleBehaviour(env, kinds, probability, ORACLE_REACTION, seed=seed, oracle=oracle)
    return TeacherBehaviour(make_teacher(oracle, kinds, human={}, seed=seed), env, seed)


class Watching:
    """A participant who only watches: a condition that takes no feedback or advice."""

    def react(self, page: SimulatedPage, paint: Paint) -> list[tuple[float, dict[str, Any]]]:
        """Nothing to press."""
        return []
