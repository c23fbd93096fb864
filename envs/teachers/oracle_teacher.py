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

from envs.teachers.base import Interaction, InteractionKind, Oracle, StepView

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

    Each requested kind is its own channel with its own draw: with both kinds and p = 0.5 a step
    gets feedback half of the time, advice half of the time, and both a quarter of the time.
    Feedback judges ``view.planned_action``, the action shown to the teacher. Events refer to
    ``view.step`` and happen at ``view.time + delay``; the thesis's oracle has delay 0.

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
    ) -> None:
        if delay < 0:
            raise ValueError(f"delay must be >= 0 seconds, got {delay}")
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
        """Each requested kind with probability p, drawn independently, at ``view.time + delay``."""
        asked = self._rng.random(len(self.kinds)) < self.probability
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
) -> OracleTeacher | HumanLikeTeacher:
    """The thesis's oracle teacher when ``human`` is None, else a human-like one so configured.

    ``human`` is a settings table (an experiment file's ``[teacher.human]``, say) or a
    ``HumanModel``; ``{}`` gives the model's defaults. An unknown key raises ValueError naming it
    and the valid ones.
    """
    if human is None:
        return OracleTeacher(oracle, kinds, probability, seed=seed)
    # Imported here: the human-like teacher builds on this module.
    from dataclasses import asdict

    from envs.teachers.human_like import HumanLikeTeacher, HumanModel

    settings = asdict(human) if isinstance(human, HumanModel) else dict(human)
    model = HumanModel.from_settings(settings)  # checks keys before they meet the signature
    return HumanLikeTeacher(oracle, kinds, probability, seed, **asdict(model))
