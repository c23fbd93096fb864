"""Simulated preference teachers: B-Pref's scripted teachers (Lee et al. 2021), oracle-based.

A teacher compares two clips by their *true return* and answers by one of B-Pref's rules:

- ``oracle``: the clip with the higher return; equal returns are "equally good";
- ``stoch``: left with probability sigmoid(beta (R_left - R_right)), Boltzmann-rational;
- ``mistake``: the oracle's answer, flipped with probability ``epsilon``;
- ``skip``: "can't tell" when both returns lie in the lowest ``skip`` fraction of the range of
  returns seen so far in the run, else the oracle's answer;
- ``equal``: "equally good" when the returns differ by less than ``equal`` times that range;
- ``myopic``: the oracle's rule on returns that weigh later steps more, sum_t gamma^(T-1-t) r_t.

The true return of a clip is the environment's reward plus the shaping of the environment's
oracle, r_t + Phi(s_t+1) - Phi(s_t) (potential-based shaping keeps the optimal policy, Ng et
al. 1999). Without it, Mountain Car's clips would all be worth -1 per step and every answer
"equally good". Phi is minus the oracle's distance to the nearest goal on the gridworld (the
thesis's feedback oracle, 5.1.1) and the car's mechanical energy on Mountain Car, scaled so that
from rest at the start to rest at the flag it is worth 100; other environments use the return.

``PreferenceTeacher`` answers after ``answer_seconds`` (once the clips have played).
``make_preference_teacher`` with ``human`` settings applies the human-like teacher's reaction
delays, slips and per-episode budget (``envs.teachers.human_like.HumanModel``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.preferences.clips import Answer, Clip, Query
from envs.teachers.human_like import HumanModel, reaction_delays
from envs.teachers.oracle_teacher import teacher_generators
from envs.typos import did_you_mean

RULES = ("oracle", "stoch", "mistake", "skip", "equal", "myopic")

Potential = Callable[[Any, Any], float]
"""Phi(env, state): the shaping potential of a state."""


def gridworld_potential(env: Any, state: Any) -> float:
    """Minus the steps to the nearest goal around the walls (the feedback oracle's distance)."""
    from envs.teachers.grid_oracles import GridworldOracle

    oracle = _cached(env, "gridworld", GridworldOracle)
    return -float(oracle.plan(env).distances[int(state[0]), int(state[1])])


def _mc_energy(position: float, velocity: float) -> float:
    # MountainCar-v0: v' = v + 0.001 (a - 1) - 0.0025 cos(3x), so the potential energy per unit
    # mass is 0.0025 sin(3x) / 3.
    return 0.5 * velocity**2 + 0.0025 * math.sin(3.0 * position) / 3.0


MC_ENERGY_SPAN = _mc_energy(0.5, 0.0) - _mc_energy(-0.5, 0.0)
"""Mechanical energy from rest at the middle of the start area (-0.5) to rest at the flag."""


def mountain_car_potential(env: Any, state: Any) -> float:
    """The car's mechanical energy, 100 from rest at the start to rest at the flag."""
    position, velocity = float(state[0]), float(state[1])
    return 100.0 * _mc_energy(position, velocity) / MC_ENERGY_SPAN


POTENTIALS: dict[str, Potential] = {
    "gridworld": gridworld_potential,
    "mountain_car": mountain_car_potential,
}
"""Environment name -> the shaping potential of its preference teacher."""

_ORACLES: dict[tuple[int, str], Any] = {}


def _cached(env: Any, name: str, cls: type) -> Any:
    key = (id(env.unwrapped), name)
    if key not in _ORACLES:
        _ORACLES.clear()  # one environment at a time: keep the cache small
        _ORACLES[key] = cls()
    return _ORACLES[key]


def true_rewards(clip: Clip, potential: Potential | None, env: Any) -> np.ndarray:
    """The clip's true reward per step: the env's reward plus the potential's shaping."""
    rewards = np.asarray(clip.rewards, dtype=np.float64).copy()
    if potential is not None:
        phi = np.array([potential(env, s) for s in clip.states])
        rewards += phi[1:] - phi[:-1]
    return rewards


@dataclass(frozen=True)
class Reply:
    """A teacher's answer to a query and how long it took after the clips were shown."""

    answer: Answer | None
    """None: the teacher did not answer (its budget was spent)."""
    seconds: float


class PreferenceTeacher:
    """A B-Pref scripted teacher on one environment (see the module docstring for the rules).

    Args:
        rule: one of ``RULES``.
        potential: the shaping potential; None: the plain return.
        beta: rationality of ``stoch``.
        epsilon: flip probability of ``mistake``.
        skip: fraction of the range of returns seen below which ``skip`` cannot tell.
        equal: fraction of that range below which ``equal`` calls the clips equally good.
        gamma: weight of earlier steps of ``myopic``.
        answer_seconds: seconds from the end of the clips to the answer.
        seed: seeds ``stoch`` and ``mistake``.
    """

    def __init__(
        self,
        rule: str = "oracle",
        potential: Potential | None = None,
        beta: float = 1.0,
        epsilon: float = 0.1,
        skip: float = 0.3,
        equal: float = 0.1,
        gamma: float = 0.9,
        answer_seconds: float = 1.0,
        seed: int | None = None,
    ) -> None:
        if rule not in RULES:
            raise ValueError(f"preference teacher rule must be one of {RULES}, got {rule!r}")
        for name, value in (("epsilon", epsilon), ("skip", skip), ("equal", equal)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {value}")
        if not 0.0 < gamma <= 1.0 or beta < 0 or answer_seconds < 0:
            raise ValueError("need 0 < gamma <= 1, beta >= 0 and answer_seconds >= 0")
        self.rule = rule
        self.potential = potential
        self.beta, self.epsilon, self.skip, self.equal = beta, epsilon, skip, equal
        self.gamma = gamma
        self.answer_seconds = float(answer_seconds)
        self.seed = seed
        self.begin_run(seed)

    def begin_run(self, seed: int | None) -> None:
        """Reseed and forget the returns seen; None means the constructor's seed."""
        (self._rng,) = teacher_generators(self.seed if seed is None else seed, 1)
        self._low, self._high = math.inf, -math.inf

    def begin_episode(self, episode: int) -> None:
        """A scripted teacher is the same in every episode."""

    def clip_return(self, env: Any, clip: Clip) -> float:
        """The clip's true return as this teacher weighs it (``myopic``: later steps more)."""
        rewards = true_rewards(clip, self.potential, env)
        if self.rule == "myopic":
            weights = self.gamma ** np.arange(len(rewards) - 1, -1, -1, dtype=np.float64)
            return float(weights @ rewards)
        return float(rewards.sum())

    def judge(self, left: float, right: float) -> Answer:
        """The answer this teacher's rule gives for clips of true returns ``left``, ``right``."""
        self._low = min(self._low, left, right)
        self._high = max(self._high, left, right)
        span = self._high - self._low
        best = Answer.LEFT if left > right else Answer.RIGHT if right > left else Answer.EQUAL
        if self.rule == "stoch":
            p_left = 1.0 / (1.0 + math.exp(-self.beta * (left - right)))
            return Answer.LEFT if self._rng.random() < p_left else Answer.RIGHT
        if self.rule == "mistake":
            flip = self._rng.random() < self.epsilon
            if flip and best is not Answer.EQUAL:
                return Answer.RIGHT if best is Answer.LEFT else Answer.LEFT
        if self.rule == "skip" and max(left, right) < self._low + self.skip * span:
            return Answer.CANT_TELL
        if self.rule == "equal" and abs(left - right) < self.equal * span:
            return Answer.EQUAL
        return best

    def answer(self, env: Any, query: Query) -> Reply:
        """The answer to ``query`` and the seconds it takes once the clips have been shown."""
        left, right = self.clip_return(env, query.left), self.clip_return(env, query.right)
        return Reply(self.judge(left, right), self.answer_seconds)


class HumanLikePreferences:
    """A scripted preference teacher with a participant's delays, slips and budget.

    The answer comes ``answer_seconds`` plus a reaction delay of the human model's law after
    the clips; with probability ``error`` left and right are swapped (a slip); once ``budget``
    queries are answered in an episode the rest stay unanswered.
    """

    def __init__(self, scripted: PreferenceTeacher, model: HumanModel, seed: int | None = None):
        self.scripted = scripted
        self.model = model
        self.seed = seed
        self.begin_run(seed)

    def begin_run(self, seed: int | None) -> None:
        """Reseed both the rule and the human streams; forget the budget."""
        seed = self.seed if seed is None else seed
        self.scripted.begin_run(seed)
        self._delay_rng, self._slip_rng = teacher_generators(None if seed is None else seed + 1, 2)
        self._spent = 0

    def begin_episode(self, episode: int) -> None:
        """Refill the budget."""
        self._spent = 0

    def answer(self, env: Any, query: Query) -> Reply:
        """The scripted answer, late, perhaps slipped, or none once the budget is spent."""
        delay = float(reaction_delays(self.model, self._delay_rng, 1)[0])
        seconds = self.scripted.answer_seconds + delay
        slipped = self._slip_rng.random() < self.model.error
        if self.model.budget is not None and self._spent >= self.model.budget:
            return Reply(None, seconds)
        self._spent += 1
        answer = self.scripted.answer(env, query).answer
        if slipped and answer in (Answer.LEFT, Answer.RIGHT):
            answer = Answer.RIGHT if answer is Answer.LEFT else Answer.LEFT
        return Reply(answer, seconds)


SETTINGS = ("rule", "beta", "epsilon", "skip", "equal", "gamma", "answer_seconds")


def make_preference_teacher(
    env: str,
    settings: Mapping[str, Any] | None = None,
    human: Mapping[str, Any] | None = None,
    seed: int | None = None,
) -> PreferenceTeacher | HumanLikePreferences:
    """The preference teacher of environment ``env``: B-Pref ``settings`` (rule, beta, ...),
    made human-like when ``human`` settings are given (``{}``: the human model's defaults)."""
    settings = dict(settings or {})
    for key in settings:
        if key not in SETTINGS:
            hint = did_you_mean(key, SETTINGS)
            raise ValueError(
                f"unknown preference teacher setting {key!r}{hint}; valid: {', '.join(SETTINGS)}"
            )
    scripted = PreferenceTeacher(potential=POTENTIALS.get(env), seed=seed, **settings)
    if human is None:
        return scripted
    return HumanLikePreferences(scripted, HumanModel.from_settings(human), seed)
