"""A simulated participant: an oracle seen through the ways real trainers differ from it.

The thesis's oracles answer at once, never err and never change their mind (5.1). The user
studies (5.3) showed people who press late (TAMER assumes 0.2-0.9 s, 5.3.1), make mistakes,
interact less as a run goes on (5.3.2), "got stuck with one direction" or "just kept on giving
advice" (5.3.1), and who may only give a limited number of interactions per episode (5.3.5).
``HumanModel`` holds one setting per such difference; ``HumanLikeTeacher`` applies them to any
oracle; ``oracle_teacher.make_teacher`` builds either teacher from an experiment file's settings.

A late press keeps ``step`` (the step the teacher judged) but its ``time`` lies after the step
appeared. The agent credits feedback by time, so a late press lands on later steps; that is the
effect the model exists to reproduce.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np

from envs.teachers.base import Draw, Interaction, InteractionKind, Oracle, StepView
from envs.teachers.oracle_teacher import (
    base_probability,
    check_draw,
    drawn_kinds,
    teacher_generators,
    teacher_kinds,
)
from envs.typos import check_settings

DelayLaw = Literal["uniform", "lognormal", "gamma"]
DELAY_LAWS: tuple[DelayLaw, ...] = ("uniform", "lognormal", "gamma")

Strategy = Literal["oracle", "favourite", "lazy"]
DRIFT_STRATEGIES: tuple[Strategy, ...] = ("favourite", "lazy")


@dataclass(frozen=True)
class HumanModel:
    """How a simulated participant departs from the oracle; the defaults only add the delay."""

    delay: DelayLaw = "uniform"
    """Law of the reaction delay between seeing a step and pressing: uniform, lognormal or gamma."""
    delay_low: float = 0.2
    """Uniform law: shortest delay in seconds (the thesis's min_react)."""
    delay_high: float = 0.9
    """Uniform law: longest delay in seconds (the thesis's max_react)."""
    delay_median: float = 0.5
    """Lognormal law: median delay in seconds."""
    delay_sigma: float = 0.4
    """Lognormal law: standard deviation of the delay's logarithm."""
    delay_mean: float = 0.55
    """Gamma law: mean delay in seconds before clipping."""
    delay_shape: float = 4.0
    """Gamma law: shape k; larger k gives delays closer to the mean (sd = mean / sqrt(k))."""
    delay_min: float = 0.1
    """Lognormal and gamma laws: delays below this are raised to it (seconds)."""
    delay_max: float = 2.0
    """Lognormal and gamma laws: delays above this are lowered to it (seconds)."""
    error: float = 0.0
    """Probability that an interaction is a slip: feedback flipped, advice of another action."""
    feedback_error: float | None = None
    """Probability that a feedback is a slip, when judging an action is harder than naming one
    (5.3.2: "two displays to watch"); None: ``error``."""
    sparsity: float | None = None
    """Probability of interacting at a step, per kind; overrides the oracle's default and the
    teacher's probability when given."""
    fatigue: float = 0.0
    """Fall of the interaction rate per episode: p_e = p * max((1 - fatigue)^e, fatigue_floor)."""
    fatigue_floor: float = 0.2
    """Fraction of the first episode's rate that remains however tired (participants never
    stopped entirely, 5.3.2)."""
    session_fatigue: float = 0.0
    """Fall of the rate per episode of the whole session, which a new run does not undo: a
    participant who already trained for E episodes (``session_episode``) starts at
    (1 - session_fatigue)^E of the rate; both falls multiply, floored by ``fatigue_floor``."""
    session_episode: int = 0
    """Episodes the participant trained earlier in the session, in other runs and conditions
    (a user study's runner sets it; 0 for a run on its own)."""
    drift: float = 0.0
    """Probability, at the start of each episode after the first, of switching for the rest of
    the run from the oracle's rule to ``drift_strategy``."""
    drift_strategy: Literal["favourite", "lazy"] = "favourite"
    """After a drift. favourite: reward only a favourite action and advise only it, whatever the
    state. lazy: speak up only against mistakes, i.e. only negative feedback, and advice only when
    the planned action is not the oracle's."""
    drift_action: int | None = None
    """The favourite action; None draws one uniformly when the drift happens."""
    budget: int | None = None
    """Interactions allowed per episode (the study's interaction limit); None: unlimited."""

    def __post_init__(self) -> None:
        if self.delay not in DELAY_LAWS:
            raise ValueError(f"unknown delay law {self.delay!r}; expected one of {DELAY_LAWS}")
        if not 0.0 <= self.delay_low <= self.delay_high:
            raise ValueError(
                f"need 0 <= delay_low <= delay_high, got {self.delay_low}, {self.delay_high}"
            )
        if not 0.0 <= self.delay_min <= self.delay_max:
            raise ValueError(
                f"need 0 <= delay_min <= delay_max, got {self.delay_min}, {self.delay_max}"
            )
        for name in ("delay_median", "delay_mean", "delay_shape"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.delay_sigma < 0:
            raise ValueError(f"delay_sigma must be >= 0, got {self.delay_sigma}")
        for name in (
            "error",
            "feedback_error",
            "sparsity",
            "fatigue",
            "fatigue_floor",
            "session_fatigue",
            "drift",
        ):
            value = getattr(self, name)
            if value is not None and not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {value}")
        if self.drift_strategy not in DRIFT_STRATEGIES:
            raise ValueError(
                f"unknown drift_strategy {self.drift_strategy!r}; "
                f"expected one of {DRIFT_STRATEGIES}"
            )
        for name in ("drift_action", "budget", "session_episode"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value < 0):
                raise ValueError(f"{name} must be None or an integer >= 0, got {value!r}")

    @classmethod
    def from_settings(cls, settings: Mapping[str, Any]) -> HumanModel:
        """A model from a settings table; an unknown key raises ValueError naming the valid ones."""
        check_settings(settings, [f.name for f in fields(cls)], "human teacher")
        return cls(**settings)

    @classmethod
    def field_docs(cls) -> dict[str, str]:
        """Each setting's docstring, for command-line help and experiment-file comments."""
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
        body = tree.body[0].body  # type: ignore[attr-defined]
        docs: dict[str, str] = {}
        for node, after in zip(body, body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                docs[node.target.id] = " ".join(after.value.value.split())
        return docs


def reaction_delays(model: HumanModel, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` reaction delays in seconds from the model's delay law."""
    if model.delay == "uniform":
        return rng.uniform(model.delay_low, model.delay_high, n)
    if model.delay == "lognormal":
        raw = model.delay_median * np.exp(model.delay_sigma * rng.standard_normal(n))
    else:
        raw = rng.gamma(model.delay_shape, model.delay_mean / model.delay_shape, n)
    return np.clip(raw, model.delay_min, model.delay_max)


def fatigued_probability(
    probability: float,
    fatigue: float,
    floor: float,
    episode: int,
    session_fatigue: float = 0.0,
    session_episode: int = 0,
) -> float:
    """The interaction rate in ``episode`` of a run that starts ``session_episode`` episodes
    into the session: p * max((1 - fatigue)^e * (1 - session_fatigue)^(E + e), floor)."""
    tired = (1.0 - fatigue) ** episode * (1.0 - session_fatigue) ** (session_episode + episode)
    return probability * max(tired, floor)


def number_of_actions(env: Any) -> int:
    """How many discrete actions ``env`` has, from its action space."""
    n = getattr(getattr(env, "action_space", None), "n", None)
    if n is None:
        raise ValueError(f"{type(env).__name__} has no discrete action_space; cannot pick actions")
    return int(n)


def other_action(action: int, u: float, n_actions: int) -> int:
    """An action other than ``action``, uniform over the remaining ones for ``u`` in [0, 1)."""
    if n_actions < 2:
        raise ValueError("a wrong advice needs at least two actions")
    return (action + 1 + int(u * (n_actions - 1))) % n_actions


class HumanLikeTeacher:
    """Any oracle made to behave like a study participant, as ``HumanModel``'s settings say.

    At each step the teacher interacts with the episode's rate (``sparsity``, else
    ``probability``, else the oracle's default, lowered by ``fatigue``) while the episode's
    ``budget`` lasts; a teacher of feedback and advice decides by ``draw`` as the oracle teacher
    does: ``"step"``, one draw and then one kind at random, or ``"kind"``, each kind on its own.
    It answers by its current strategy (the oracle's rule until a drift), slips with probability
    ``error``, and presses after a reaction delay: ``step`` is ``view.step``, ``time`` is
    ``view.time`` plus the delay.

    Randomness comes from four streams (whether to interact, delays, slips, drift), each drawing
    the same amount at every step whatever the other settings (the draw rule aside), so two
    teachers with the same seed that differ in one setting make the same draws at the same steps:
    with and without ``error``, say, they interact at the same steps at the same times. With the
    default settings it interacts at the same steps as an ``OracleTeacher`` of the same seed and
    draw rule, only later. The same seed gives the same events; ``begin_run(None)`` falls back
    to the constructor's seed.
    """

    def __init__(
        self,
        oracle: Oracle,
        kinds: str | Iterable[str] = ("feedback",),
        probability: float | None = None,
        seed: int | None = None,
        draw: Draw = "step",
        **settings: Any,
    ) -> None:
        self.model = HumanModel.from_settings(settings)
        self.draw = check_draw(draw)
        self.oracle = oracle
        self.kinds = teacher_kinds(kinds)
        sparsity = self.model.sparsity
        self.probability = base_probability(oracle, probability if sparsity is None else sparsity)
        self.seed = seed
        self.begin_run(seed)

    @property
    def strategy(self) -> Strategy:
        """How the teacher answers now: ``"oracle"`` until a drift, then the drift strategy."""
        return self._strategy

    @property
    def drifted_at(self) -> int | None:
        """The episode in which the strategy drifted, or None."""
        return self._drifted_at

    @property
    def rate(self) -> float:
        """This episode's probability of interacting at a step, per kind."""
        model = self.model
        return fatigued_probability(
            self.probability,
            model.fatigue,
            model.fatigue_floor,
            self._episode,
            model.session_fatigue,
            model.session_episode,
        )

    def begin_run(self, seed: int | None) -> None:
        """Reseed and forget the last run's episode, budget and drift."""
        streams = teacher_generators(self.seed if seed is None else seed, 4)
        self._interact_rng, self._delay_rng, self._slip_rng, self._drift_rng = streams
        self._episode = 0
        self._spent = 0
        self._strategy: Strategy = "oracle"
        self._drifted_at: int | None = None
        self._favourite_u = 0.0

    def begin_episode(self, episode: int) -> None:
        """Refill the budget, tire by one more episode, and perhaps drift for good."""
        self._episode = episode
        self._spent = 0
        trigger, favourite_u = self._drift_rng.random(2)
        if self._strategy == "oracle" and episode > 0 and trigger < self.model.drift:
            self._strategy = self.model.drift_strategy
            self._drifted_at = episode
            self._favourite_u = float(favourite_u)

    def react(self, env: Any, view: StepView) -> list[Interaction]:
        """This step's interactions, in order of time; their times lie after ``view.time``."""
        k = len(self.kinds)
        asked = drawn_kinds(self._interact_rng, self.kinds, self.rate, self.draw)
        delays = reaction_delays(self.model, self._delay_rng, k)
        slips = self._slip_rng.random((k, 2))
        events = []
        for kind, ask, delay, slip in zip(self.kinds, asked, delays, slips, strict=True):
            event = self._answer(env, view, kind, view.time + float(delay), slip) if ask else None
            if event is not None:
                events.append(event)
        events.sort(key=lambda event: event.time)
        if self.model.budget is not None:
            # The earlier press uses up the budget first.
            events = events[: max(self.model.budget - self._spent, 0)]
        self._spent += len(events)
        return events

    def _answer(
        self, env: Any, view: StepView, kind: InteractionKind, time: float, slip: np.ndarray
    ) -> Interaction | None:
        """One interaction by the current strategy, perhaps a slip; None when it stays silent."""
        model = self.model
        error = model.error
        if kind == "feedback" and model.feedback_error is not None:
            error = model.feedback_error
        slipped = slip[0] < error
        if kind == "feedback":
            value = self._feedback(env, view)
            if value is None:
                return None
            return Interaction("feedback", time, view.step, value=-value if slipped else value)
        action = self._advice(env, view)
        if action is None:
            return None
        if slipped:
            action = other_action(action, float(slip[1]), number_of_actions(env))
        return Interaction("advice", time, view.step, action=action)

    def _feedback(self, env: Any, view: StepView) -> int | None:
        if self._strategy == "favourite":
            return 1 if view.planned_action == self._favourite(env) else -1
        value = int(self.oracle.feedback(env, view.state, view.planned_action))
        if self._strategy == "lazy" and value > 0:
            return None
        return value

    def _advice(self, env: Any, view: StepView) -> int | None:
        if self._strategy == "favourite":
            return self._favourite(env)
        action = int(self.oracle.advice(env, view.state))
        if self._strategy == "lazy" and action == view.planned_action:
            return None
        return action

    def _favourite(self, env: Any) -> int:
        n_actions = number_of_actions(env)
        chosen = self.model.drift_action
        if chosen is None:
            return min(int(self._favourite_u * n_actions), n_actions - 1)
        if chosen >= n_actions:
            raise ValueError(f"drift_action {chosen} is not one of the env's {n_actions} actions")
        return chosen
