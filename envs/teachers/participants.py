"""The participants of a simulated user study: one calibrated human-like teacher, and how people
differ from it.

The thesis's participants were not one trainer five times: "some users provided much more
interaction than others" (5.3.2, figure 5.11), some "got stuck with one direction" (5.3.1) while
others kept on giving advice. ``Population`` holds a typical participant (the human-like
teacher's settings, calibrated once for all four studies; docs/user-studies.md says from what)
and the spread around it; ``Population.draw`` makes participant i of a study, the same for the
same seed, and ``Participant.human`` gives the settings of that participant's teacher
(``envs.teachers.human_like.HumanModel``) for one run of one condition.

A participant's interaction rate is in presses per second, not per step: the same person presses
about as often on the Mountain Car's 0.068 s steps as on the taxi's 1.2 s ones, so a step of
``w`` seconds gets an interaction with probability ``min(rate * w, 1)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from envs.teachers.human_like import DRIFT_STRATEGIES, Strategy
from envs.typos import check_settings

_PARTICIPANT_STREAM = 0x9A47
"""Salts a study's seed, so participants' draws share nothing with the runs' seeds."""


@dataclass(frozen=True)
class Population:
    """The typical participant and the spread of participants around them; the defaults are the
    calibration of docs/user-studies.md."""

    presses_per_second: float = 0.75
    """The typical participant's interactions per second of training, per kind offered."""
    rate_spread: float = 0.5
    """Standard deviation of the logarithm of a participant's rate around the typical one
    (0.5: two participants in three lie within a factor of 1.65 of it)."""
    delay_low: float = 0.2
    """The typical participant's shortest reaction delay, seconds (TAMER's min_react)."""
    delay_high: float = 0.9
    """The typical participant's longest reaction delay, seconds (TAMER's max_react)."""
    delay_spread: float = 0.2
    """Standard deviation of the logarithm of the factor that scales a participant's delays."""
    error: float = 0.05
    """The typical participant's probability that an interaction is a slip."""
    error_spread: float = 0.5
    """Standard deviation of the logarithm of a participant's slip probability."""
    feedback_error: float | None = None
    """The typical participant's slip probability for feedback, if it differs from ``error``
    (scaled by the same factor of the participant); None: ``error``."""
    drift: float = 0.05
    """The typical participant's probability per episode of drifting to another strategy."""
    drift_spread: float = 1.0
    """Standard deviation of the logarithm of a participant's drift probability."""
    lazy_share: float = 0.5
    """Share of participants who drift to "lazy" (speak up only against mistakes); the others
    drift to "favourite" (one action is always right)."""
    fatigue: float = 0.03
    """Fall of the rate per episode of a run (HumanModel.fatigue)."""
    session_fatigue: float = 0.005
    """Fall of the rate per episode of the session, carried over runs and conditions."""
    fatigue_floor: float = 0.2
    """Fraction of the rate that remains however tired."""

    def __post_init__(self) -> None:
        for name in ("presses_per_second", "delay_high"):
            if getattr(self, name) <= 0:
                raise ValueError(f"participants.{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.delay_low <= self.delay_high:
            raise ValueError(
                "participants: need 0 <= delay_low <= delay_high, "
                f"got {self.delay_low}, {self.delay_high}"
            )
        for name in ("rate_spread", "delay_spread", "error_spread", "drift_spread"):
            if getattr(self, name) < 0:
                raise ValueError(f"participants.{name} must be >= 0, got {getattr(self, name)}")
        for name in (
            "error",
            "feedback_error",
            "drift",
            "lazy_share",
            "fatigue",
            "session_fatigue",
            "fatigue_floor",
        ):
            value = getattr(self, name)
            if value is not None and not 0.0 <= value <= 1.0:
                raise ValueError(
                    f"participants.{name} must lie in [0, 1], got {getattr(self, name)}"
                )

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> Population:
        """A population from a ``[participants]`` table; an unknown key names the valid ones."""
        check_settings(settings, [f.name for f in fields(cls)], "participants")
        return cls(**settings)

    def draw(self, index: int, seed: int) -> Participant:
        """Participant ``index`` of a study seeded ``seed``; the same arguments, the same person."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, index, _PARTICIPANT_STREAM]))
        rate, delay, error, drift = np.exp(
            rng.standard_normal(4)
            * [self.rate_spread, self.delay_spread, self.error_spread, self.drift_spread]
        )
        lazy = rng.random() < self.lazy_share
        return Participant(
            index=index,
            presses_per_second=float(self.presses_per_second * rate),
            delay_low=float(self.delay_low * delay),
            delay_high=float(self.delay_high * delay),
            error=float(min(self.error * error, 1.0)),
            feedback_error=None
            if self.feedback_error is None
            else float(min(self.feedback_error * error, 1.0)),
            drift=float(min(self.drift * drift, 1.0)),
            drift_strategy="lazy" if lazy else "favourite",
            population=self,
        )


@dataclass(frozen=True)
class Participant:
    """One simulated participant: their own rate, delays, slips and drift."""

    index: int
    presses_per_second: float
    delay_low: float
    delay_high: float
    error: float
    drift: float
    drift_strategy: Strategy
    population: Population
    feedback_error: float | None = None

    def __post_init__(self) -> None:
        if self.drift_strategy not in DRIFT_STRATEGIES:
            raise ValueError(f"unknown drift_strategy {self.drift_strategy!r}")

    def probability(self, step_wait: float) -> float:
        """This participant's chance of interacting in a step of ``step_wait`` seconds."""
        return min(self.presses_per_second * step_wait, 1.0)

    def human(self, step_wait: float, session_episode: int = 0) -> dict[str, Any]:
        """The HumanModel settings of this participant's teacher for a run at ``step_wait``
        seconds a step that starts ``session_episode`` episodes into their session."""
        population = self.population
        settings: dict[str, Any] = {
            "delay": "uniform",
            "delay_low": self.delay_low,
            "delay_high": self.delay_high,
            "error": self.error,
            "sparsity": self.probability(step_wait),
            "fatigue": population.fatigue,
            "fatigue_floor": population.fatigue_floor,
            "session_fatigue": population.session_fatigue,
            "session_episode": session_episode,
            "drift": self.drift,
            "drift_strategy": self.drift_strategy,
        }
        if self.feedback_error is not None:
            settings["feedback_error"] = self.feedback_error
        return settings
