"""The thesis's simulated teacher: an oracle's answers as timestamped interaction events.

In the simulations (thesis 5.1, 5.2) the oracle is asked at each step with a fixed probability,
50 % on the grids and 5 % on Mountain Car, and answers at once with the right feedback on the
planned action or the action it prescribes. ``OracleTeacher`` turns those answers into the same
``Interaction`` records a participant's browser produces, so the episode loop cannot tell them
apart.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from envs.teachers.base import DRAWS, Draw, Interaction, InteractionKind, Oracle, StepView

if TYPE_CHECKING:
    from envs.teachers.human_like import HumanLikeTeacher, HumanModel

ORACLE_KINDS: tuple[InteractionKind, ...] = ("feedback", "advice")
"""The kinds an oracle can give; a veto needs a participant."""

# Salts the run seed, so that a teacher and an agent seeded with the same run seed draw
# unrelated numbers (otherwise exploration and interaction would be correlated).
_TEACHER_STREAM = 0x7EAC


def teacher_kinds(kinds: str | Iterable[str]) -> tuple[InteractionKind, ...]:
    """``kinds`` as a tuple without repeats, checked against what an oracle can give.

    An empty tuple is allowed: the teacher of a baseline that learns from reward alone.
    """
    requested = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    for kind in requested:
        if kind not in ORACLE_KINDS:
            raise ValueError(f"an oracle cannot give {kind!r}; it gives one of {ORACLE_KINDS}")
    return cast(tuple[InteractionKind, ...], tuple(dict.fromkeys(requested)))


def base_probability(oracle: Oracle, probability: float | None) -> float:
    """The per-step interaction probability: ``probability``, else the oracle's default."""
    if probability is None:
        probability = getattr(oracle, "default_probability", None)
        if probability is None:
            name = type(oracle).__name__
            raise ValueError(f"{name} has no default_probability; pass probability explicitly")
    probability = float(probability)
    if not 0.0 <= probability <= 1.0:
        raise ValueError(f"probability must lie in [0, 1], got {probability}")
    return probability


def teacher_generators(seed: int | None, streams: int) -> list[np.random.Generator]:
    """``streams`` independent generators for one run; fresh entropy when ``seed`` is None."""
    entropy = np.random.SeedSequence(seed).entropy
    return [
        np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(_TEACHER_STREAM, i)))
        for i in range(streams)
    ]


def check_draw(draw: str) -> Draw:
    """``draw`` if it is one of :data:`envs.teachers.base.DRAWS`; else ValueError naming them."""
    if draw not in DRAWS:
        raise ValueError(f"draw must be one of {', '.join(DRAWS)}, got {draw!r}")
    return cast(Draw, draw)


def drawn_kinds(
    rng: np.random.Generator, kinds: tuple[InteractionKind, ...], probability: float, draw: Draw
) -> list[bool]:
    """Which of ``kinds`` the teacher gives at this step, by the draw rule ``draw``.

    With one kind both rules draw one number, the same one: a single-kind teacher's events do
    not depend on the rule.
    """
    if draw == "kind" or len(kinds) <= 1:
        return [bool(x) for x in rng.random(len(kinds)) < probability]
    if rng.random() >= probability:
        return [False] * len(kinds)
    chosen = int(rng.integers(len(kinds)))
    return [i == chosen for i in range(len(kinds))]


def oracle_answer(
    oracle: Oracle, env: Any, view: StepView, kind: InteractionKind, time: float
) -> Interaction:
    """The oracle's feedback on the planned action, or its advice, about the step in ``view``."""
    if kind == "feedback":
        value = int(oracle.feedback(env, view.state, view.planned_action))
        return Interaction("feedback", time, view.step, value=value)
    return Interaction("advice", time, view.step, action=int(oracle.advice(env, view.state)))


class OracleTeacher:
    """An oracle asked at each step with probability p that answers after a fixed delay.

    ``draw`` says how a teacher of both kinds decides (:data:`envs.teachers.base.Draw`): by
    default ("step") one draw per step with probability p picks one kind at random, so that an
    algorithm learning from feedback and advice is taught as often as one learning from either
    (thesis 5.1: "a probability of 50 % that feedback/advice is given" at each step); with
    "kind" each kind has its own draw, and with p = 0.5 a step gets feedback half of the time,
    advice half of the time, both a quarter of the time. Feedback judges
    ``view.planned_action``, the action shown to the teacher. Events refer to ``view.step`` and
    happen at ``view.time + delay``; the thesis's oracle has delay 0.

    The constructor's ``seed`` is used whenever ``begin_run`` gets None; the same seed gives
    the same events.
    """

    def __init__(
        self,
        oracle: Oracle,
        kinds: str | Iterable[str] = ("feedback",),
        probability: float | None = None,
        delay: float = 0.0,
        seed: int | None = None,
        draw: Draw = "step",
    ) -> None:
        if delay < 0:
            raise ValueError(f"delay must be >= 0 seconds, got {delay}")
        self.draw = check_draw(draw)
        self.oracle = oracle
        self.kinds = teacher_kinds(kinds)
        self.probability = base_probability(oracle, probability)
        self.delay = float(delay)
        self.seed = seed
        self.begin_run(seed)

    def begin_run(self, seed: int | None) -> None:
        """Reseed: the same seed gives the same events; None means the constructor's seed."""
        (self._rng,) = teacher_generators(self.seed if seed is None else seed, 1)

    def begin_episode(self, episode: int) -> None:
        """An oracle is the same in every episode."""

    def react(self, env: Any, view: StepView) -> list[Interaction]:
        """The kinds drawn at this step (by ``draw``), answered at ``view.time + delay``."""
        asked = drawn_kinds(self._rng, self.kinds, self.probability, self.draw)
        time = view.time + self.delay
        return [
            oracle_answer(self.oracle, env, view, kind, time)
            for kind, ask in zip(self.kinds, asked, strict=True)
            if ask
        ]


def make_teacher(
    oracle: Oracle,
    kinds: str | Iterable[str],
    probability: float | None = None,
    human: Mapping[str, Any] | HumanModel | None = None,
    seed: int | None = None,
    draw: Draw | None = None,
) -> OracleTeacher | HumanLikeTeacher:
    """The thesis's oracle teacher when ``human`` is None, else a human-like one so configured.

    ``human`` is a settings table (an experiment file's ``[teacher.human]``, say) or a
    ``HumanModel``; ``{}`` gives the model's defaults. An unknown key raises ValueError naming it
    and the valid ones. ``draw`` is how a teacher of both kinds decides at a step, for either
    teacher (None: "step", :data:`envs.teachers.base.Draw`).
    """
    draw = check_draw(draw or "step")
    if human is None:
        return OracleTeacher(oracle, kinds, probability, seed=seed, draw=draw)
    # Imported here: the human-like teacher builds on this module.
    from dataclasses import asdict

    from envs.teachers.human_like import HumanLikeTeacher, HumanModel

    settings = asdict(human) if isinstance(human, HumanModel) else dict(human)
    model = HumanModel.from_settings(settings)  # checks keys before they meet the signature
    return HumanLikeTeacher(oracle, kinds, probability, seed, draw, **asdict(model))
