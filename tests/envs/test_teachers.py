"""The oracle teacher and the human-like teacher: rates, delays, slips, fatigue, budget, drift.

Statistical checks use 20 000 steps unless said otherwise; each tolerance is about five standard
errors of the estimate at that sample size, so a correct teacher fails with negligible
probability and a wrong law (a missing factor, a shifted range) fails for certain.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest
from gymnasium.spaces import Discrete

from envs.teachers.base import Interaction, StepView
from envs.teachers.human_like import (
    HumanLikeTeacher,
    HumanModel,
    fatigued_probability,
    other_action,
)
from envs.teachers.oracle_teacher import OracleTeacher, make_teacher

N = 20_000
N_ACTIONS = 4
STEP_SECONDS = 0.1


class FakeEnv:
    """Stands for any Coachable env: only the action space matters to a teacher."""

    action_space = Discrete(N_ACTIONS)


class FakeOracle:
    """Stands for the grid oracles: the right action in state s is s mod 4."""

    default_probability = 0.5

    def __init__(self) -> None:
        self.judged: list[tuple[int, int]] = []

    def feedback(self, env: object, state: int, action: int) -> int:
        self.judged.append((state, action))
        return 1 if action == right_action(state) else -1

    def advice(self, env: object, state: int) -> int:
        return right_action(state)


def right_action(state: int) -> int:
    return state % N_ACTIONS


def planned_action(step: int) -> int:
    """An agent that plans the right action in about a quarter of the steps."""
    return (step * 7 + step // 3) % N_ACTIONS


def view(step: int, start: float = 0.0) -> StepView:
    return StepView(
        step, state=step, planned_action=planned_action(step), time=start + step * STEP_SECONDS
    )


def run_episode(teacher, steps: int, episode: int = 0) -> list[tuple[StepView, Interaction]]:
    """(view, event) pairs of one episode of ``steps`` steps."""
    env = FakeEnv()
    teacher.begin_episode(episode)
    start = episode * steps * STEP_SECONDS
    return [
        (v, e) for step in range(steps) for v in [view(step, start)] for e in teacher.react(env, v)
    ]


def run(teacher, episodes: int, steps: int, seed: int = 0) -> list[list[Interaction]]:
    """The events of each episode of one run."""
    teacher.begin_run(seed)
    return [[e for _, e in run_episode(teacher, steps, ep)] for ep in range(episodes)]


def sigma(p: float, n: int) -> float:
    """Standard error of a fraction p estimated from n samples."""
    return float(np.sqrt(p * (1 - p) / n))


# --- OracleTeacher -----------------------------------------------------------------------------


def test_oracle_answers_at_once_judging_the_planned_action() -> None:
    oracle = FakeOracle()
    teacher = OracleTeacher(
        oracle, kinds=("feedback", "advice"), probability=1.0, seed=1, draw="kind"
    )
    pairs = run_episode(teacher, 200)
    assert len(pairs) == 400
    for v, event in pairs:
        assert event.time == v.time and event.step == v.step
        if event.kind == "feedback":
            assert event.value == (1 if v.planned_action == right_action(v.state) else -1)
        else:
            assert event.action == right_action(v.state)
    assert oracle.judged == [(s, planned_action(s)) for s in range(200)]
    assert {e.value for v, e in pairs if e.kind == "feedback"} == {1, -1}


def test_oracle_delay_moves_the_time_not_the_step() -> None:
    teacher = OracleTeacher(FakeOracle(), probability=1.0, delay=0.25, seed=1)
    for v, event in run_episode(teacher, 50):
        assert event.step == v.step
        assert event.time == pytest.approx(v.time + 0.25)


@pytest.mark.parametrize(("probability", "expected"), [(None, 0.5), (0.05, 0.05), (0.3, 0.3)])
def test_oracle_rate_is_the_probability(probability: float | None, expected: float) -> None:
    teacher = OracleTeacher(FakeOracle(), probability=probability, seed=2)
    rate = len(run_episode(teacher, N)) / N
    assert rate == pytest.approx(expected, abs=5 * sigma(expected, N))


def test_oracle_drawing_per_step_speaks_at_rate_p_with_one_kind_at_a_time() -> None:
    # The default: one draw per step, then feedback or advice with equal chance.
    teacher = OracleTeacher(FakeOracle(), kinds=("feedback", "advice"), probability=0.5, seed=3)
    assert teacher.draw == "step"
    kinds_per_step: dict[int, list[str]] = {}
    for v, event in run_episode(teacher, N):
        kinds_per_step.setdefault(v.step, []).append(event.kind)
    assert max(len(kinds) for kinds in kinds_per_step.values()) == 1
    spoken = len(kinds_per_step) / N
    feedback = sum(1 for kinds in kinds_per_step.values() if kinds == ["feedback"]) / N
    assert spoken == pytest.approx(0.5, abs=5 * sigma(0.5, N))
    assert feedback == pytest.approx(0.25, abs=5 * sigma(0.25, N))


def test_a_single_kind_teacher_gives_the_same_events_under_either_draw() -> None:
    a = run(OracleTeacher(FakeOracle(), kinds=("advice",), draw="step"), 3, 300, seed=7)
    b = run(OracleTeacher(FakeOracle(), kinds=("advice",), draw="kind"), 3, 300, seed=7)
    assert a == b


def test_an_unknown_draw_is_refused_naming_the_rules() -> None:
    with pytest.raises(ValueError, match="step, kind"):
        OracleTeacher(FakeOracle(), draw="each")
    with pytest.raises(ValueError, match="step, kind"):
        make_teacher(FakeOracle(), ("feedback", "advice"), 0.5, human={}, draw="each")


def test_oracle_kinds_are_independent_channels_when_drawn_per_kind() -> None:
    teacher = OracleTeacher(
        FakeOracle(), kinds=("feedback", "advice"), probability=0.5, seed=3, draw="kind"
    )
    kinds_per_step: dict[int, set[str]] = {}
    for v, event in run_episode(teacher, N):
        kinds_per_step.setdefault(v.step, set()).add(event.kind)
    both = sum(1 for kinds in kinds_per_step.values() if len(kinds) == 2) / N
    feedback = sum(1 for kinds in kinds_per_step.values() if "feedback" in kinds) / N
    advice = sum(1 for kinds in kinds_per_step.values() if "advice" in kinds) / N
    assert both == pytest.approx(0.25, abs=5 * sigma(0.25, N))
    assert feedback == pytest.approx(0.5, abs=5 * sigma(0.5, N))
    assert advice == pytest.approx(0.5, abs=5 * sigma(0.5, N))


def test_oracle_is_deterministic_under_the_seed() -> None:
    a = run(OracleTeacher(FakeOracle(), kinds=("feedback", "advice")), 3, 300, seed=7)
    b = run(OracleTeacher(FakeOracle(), kinds=("feedback", "advice")), 3, 300, seed=7)
    c = run(OracleTeacher(FakeOracle(), kinds=("feedback", "advice")), 3, 300, seed=8)
    assert a == b
    assert a != c


@pytest.mark.parametrize("kinds", [("veto",), ("feedbak",), ("advice", "veto")])
def test_oracle_rejects_kinds_it_cannot_give(kinds: tuple[str, ...]) -> None:
    with pytest.raises(ValueError, match="feedback"):
        OracleTeacher(FakeOracle(), kinds=kinds)


def test_teacher_without_kinds_stays_silent() -> None:
    # The teacher of a baseline that learns from the reward alone.
    assert run(OracleTeacher(FakeOracle(), kinds=(), probability=1.0), 1, 100) == [[]]
    assert run(make_teacher(FakeOracle(), (), 1.0, human={}), 1, 100) == [[]]


def test_oracle_without_default_needs_a_probability() -> None:
    class Bare(FakeOracle):
        default_probability = None

    with pytest.raises(ValueError, match="probability"):
        OracleTeacher(Bare())
    assert OracleTeacher(Bare(), probability=0.2).probability == 0.2


# --- HumanLikeTeacher: delay -------------------------------------------------------------------


def delays(teacher: HumanLikeTeacher) -> np.ndarray:
    pairs = run_episode(teacher, N)
    assert all(event.step == v.step for v, event in pairs)
    return np.array([event.time - v.time for v, event in pairs])


def test_uniform_delay_spans_the_thesis_reaction_window() -> None:
    d = delays(HumanLikeTeacher(FakeOracle(), sparsity=1.0, seed=4))
    assert len(d) == N
    # Uniform(0.2, 0.9): mean 0.55, sd 0.7 / sqrt(12) = 0.202, standard error 0.0014.
    assert d.mean() == pytest.approx(0.55, abs=0.01)
    assert 0.2 <= d.min() < 0.21
    assert 0.89 < d.max() <= 0.9


def test_lognormal_delay_has_its_median_and_is_clipped() -> None:
    teacher = HumanLikeTeacher(
        FakeOracle(),
        sparsity=1.0,
        delay="lognormal",
        delay_median=0.5,
        delay_sigma=0.4,
        delay_min=0.1,
        delay_max=0.8,
        seed=5,
    )
    d = delays(teacher)
    # Median's standard error: 1 / (2 f(m) sqrt(N)) with f(m) = 1 / (m sigma sqrt(2 pi)) -> 0.0018.
    assert np.median(d) == pytest.approx(0.5, abs=0.01)
    # P(delay > 0.8) = P(Z > ln(1.6) / 0.4 = 1.175) = 0.120: those presses sit at the clip.
    assert d.max() == pytest.approx(0.8)
    assert np.mean(np.isclose(d, 0.8)) == pytest.approx(0.120, abs=5 * sigma(0.12, N))
    assert d.min() >= 0.1


def test_gamma_delay_has_its_mean() -> None:
    teacher = HumanLikeTeacher(
        FakeOracle(), sparsity=1.0, delay="gamma", delay_mean=0.6, delay_shape=4.0, delay_max=10.0
    )
    teacher.begin_run(6)
    d = delays(teacher)
    # sd = 0.6 / sqrt(4) = 0.3, standard error 0.0021.
    assert d.mean() == pytest.approx(0.6, abs=0.01)
    assert d.std() == pytest.approx(0.3, abs=0.01)


# --- HumanLikeTeacher: rate, errors, fatigue, budget -----------------------------------------


@pytest.mark.parametrize(
    ("probability", "settings", "expected"),
    [(None, {}, 0.5), (0.2, {}, 0.2), (0.2, {"sparsity": 0.3}, 0.3)],
)
def test_interaction_rate(probability: float | None, settings: dict, expected: float) -> None:
    teacher = HumanLikeTeacher(FakeOracle(), probability=probability, seed=7, **settings)
    rate = len(run_episode(teacher, N)) / N
    assert rate == pytest.approx(expected, abs=5 * sigma(expected, N))


def test_error_flips_that_fraction_of_feedback() -> None:
    teacher = HumanLikeTeacher(FakeOracle(), sparsity=1.0, error=0.1, seed=8)
    pairs = run_episode(teacher, N)
    truth = [1 if v.planned_action == right_action(v.state) else -1 for v, _ in pairs]
    flipped = np.mean([e.value != t for (_, e), t in zip(pairs, truth, strict=True)])
    assert flipped == pytest.approx(0.1, abs=5 * sigma(0.1, N))


def test_error_replaces_advice_by_another_action() -> None:
    teacher = HumanLikeTeacher(FakeOracle(), kinds="advice", sparsity=1.0, error=0.1, seed=9)
    pairs = run_episode(teacher, N)
    wrong = [
        (right_action(v.state), e.action) for v, e in pairs if e.action != right_action(v.state)
    ]
    assert len(wrong) / N == pytest.approx(0.1, abs=5 * sigma(0.1, N))
    # The wrong action is uniform over the three others: offsets 1, 2, 3 a third each.
    offsets = np.bincount([(a - r) % N_ACTIONS for r, a in wrong], minlength=N_ACTIONS)
    assert offsets[0] == 0
    assert offsets[1:] / len(wrong) == pytest.approx([1 / 3] * 3, abs=5 * sigma(1 / 3, len(wrong)))


def test_other_action_never_returns_the_action() -> None:
    for action in range(N_ACTIONS):
        picks = {other_action(action, u, N_ACTIONS) for u in np.linspace(0, 0.999, 50)}
        assert picks == set(range(N_ACTIONS)) - {action}


def test_fatigue_law() -> None:
    # p * max(0.7^e, 0.2) with p = 0.5: 0.5, 0.35, 0.245, then the floor 0.1 from 0.7^5 = 0.168.
    assert fatigued_probability(0.5, 0.3, 0.2, 0) == 0.5
    assert fatigued_probability(0.5, 0.3, 0.2, 1) == pytest.approx(0.35)
    assert fatigued_probability(0.5, 0.3, 0.2, 2) == pytest.approx(0.245)
    assert fatigued_probability(0.5, 0.3, 0.2, 5) == pytest.approx(0.1)
    assert fatigued_probability(0.5, 0.0, 0.2, 9) == 0.5


def test_fatigue_lowers_the_rate_per_episode() -> None:
    steps = 4000
    teacher = HumanLikeTeacher(FakeOracle(), sparsity=0.5, fatigue=0.3, fatigue_floor=0.2)
    rates = [len(events) / steps for events in run(teacher, 7, steps, seed=10)]
    expected = [0.5, 0.35, 0.245, 0.1715, 0.12005, 0.1, 0.1]
    for rate, p in zip(rates, expected, strict=True):
        assert rate == pytest.approx(p, abs=5 * sigma(p, steps))
    assert rates[0] > rates[1] > rates[2] > rates[3] > rates[5]


def test_budget_caps_events_per_episode_exactly() -> None:
    teacher = HumanLikeTeacher(FakeOracle(), kinds=("feedback", "advice"), sparsity=1.0, budget=5)
    assert [len(events) for events in run(teacher, 4, 50, seed=11)] == [5, 5, 5, 5]
    silent = HumanLikeTeacher(FakeOracle(), sparsity=1.0, budget=0)
    assert run(silent, 2, 50, seed=11) == [[], []]


def test_budget_keeps_the_first_interactions_of_each_episode() -> None:
    settings = {"kinds": ("feedback", "advice"), "sparsity": 0.1, "error": 0.2, "fatigue": 0.1}
    settings["draw"] = "kind"  # both kinds at a step, so every episode passes the budget
    free = run(HumanLikeTeacher(FakeOracle(), **settings), 5, 400, seed=12)
    capped = run(HumanLikeTeacher(FakeOracle(), budget=20, **settings), 5, 400, seed=12)
    assert all(len(events) > 20 for events in free)
    for full, cut in zip(free, capped, strict=True):
        assert len(cut) == 20
        assert cut == sorted(full, key=lambda e: (e.step, e.time))[:20]


def test_same_draws_whatever_the_error_setting() -> None:
    exact = run(HumanLikeTeacher(FakeOracle(), sparsity=0.3), 2, 500, seed=13)
    sloppy = run(HumanLikeTeacher(FakeOracle(), sparsity=0.3, error=0.3), 2, 500, seed=13)
    assert [[(e.step, e.time) for e in ep] for ep in exact] == [
        [(e.step, e.time) for e in ep] for ep in sloppy
    ]
    assert exact != sloppy


@pytest.mark.parametrize("draw", ["step", "kind"])
def test_default_human_interacts_where_the_oracle_does_only_later(draw) -> None:
    kinds = ("feedback", "advice")
    oracle = run(OracleTeacher(FakeOracle(), kinds, 0.3, draw=draw), 2, 500, seed=19)
    human = run(HumanLikeTeacher(FakeOracle(), kinds, 0.3, draw=draw), 2, 500, seed=19)
    if draw == "step":  # one kind at most per step
        assert all(len({e.step for e in ep}) == len(ep) for ep in human)
    for plain, late in zip(oracle, human, strict=True):
        at_once = {(e.step, e.kind): e for e in plain}
        assert len(at_once) == len(late) > 0
        for e in late:
            same = at_once[(e.step, e.kind)]
            assert (e.value, e.action) == (same.value, same.action)
            assert 0.2 <= e.time - same.time <= 0.9


# --- HumanLikeTeacher: drift -------------------------------------------------------------------


def test_favourite_drift_rewards_and_advises_one_action_from_the_next_episode() -> None:
    teacher = HumanLikeTeacher(
        FakeOracle(), kinds=("feedback", "advice"), sparsity=1.0, drift=1.0, drift_action=2
    )
    teacher.begin_run(14)
    first = run_episode(teacher, 100, episode=0)
    assert teacher.strategy == "oracle" and teacher.drifted_at is None
    assert all(e.action == right_action(v.state) for v, e in first if e.kind == "advice")
    assert {e.action for _, e in first if e.kind == "advice"} == set(range(N_ACTIONS))
    for episode in (1, 2):
        later = run_episode(teacher, 100, episode=episode)
        assert teacher.strategy == "favourite" and teacher.drifted_at == 1
        assert {e.action for _, e in later if e.kind == "advice"} == {2}
        for v, e in later:
            if e.kind == "feedback":
                assert e.value == (1 if v.planned_action == 2 else -1)


def test_lazy_drift_only_speaks_against_mistakes() -> None:
    teacher = HumanLikeTeacher(
        FakeOracle(),
        kinds=("feedback", "advice"),
        sparsity=1.0,
        drift=1.0,
        drift_strategy="lazy",
        draw="kind",
    )
    teacher.begin_run(15)
    assert {e.value for v, e in run_episode(teacher, 100) if e.kind == "feedback"} == {1, -1}
    later = run_episode(teacher, 400, episode=1)
    assert teacher.strategy == "lazy"
    mistakes = [s for s in range(400) if planned_action(s) != right_action(s)]
    assert 0 < len(mistakes) < 400
    feedback = [(v.step, e.value) for v, e in later if e.kind == "feedback"]
    advice = [(v.step, e.action) for v, e in later if e.kind == "advice"]
    assert feedback == [(s, -1) for s in mistakes]
    assert advice == [(s, right_action(s)) for s in mistakes]


def test_drift_strikes_with_its_probability_and_lasts() -> None:
    runs = 2000
    drifted_at = []
    teacher = HumanLikeTeacher(FakeOracle(), drift=0.3)
    for seed in range(runs):
        teacher.begin_run(seed)
        strategies = []
        for episode in range(4):
            teacher.begin_episode(episode)
            strategies.append(teacher.strategy)
        # Once drifted, the teacher never returns to the oracle's rule.
        first = strategies.index("favourite") if "favourite" in strategies else len(strategies)
        assert strategies[first:] == ["favourite"] * (len(strategies) - first)
        assert strategies[0] == "oracle"
        drifted_at.append(teacher.drifted_at)
    at_one = drifted_at.count(1) / runs
    by_three = sum(d is not None for d in drifted_at) / runs  # 1 - 0.7^3 = 0.657
    assert at_one == pytest.approx(0.3, abs=5 * sigma(0.3, runs))
    assert by_three == pytest.approx(0.657, abs=5 * sigma(0.657, runs))


def test_random_favourite_is_drawn_once_per_run() -> None:
    favourites = set()
    for seed in range(40):
        teacher = HumanLikeTeacher(FakeOracle(), kinds="advice", sparsity=1.0, drift=1.0)
        teacher.begin_run(seed)
        run_episode(teacher, 5, episode=0)
        chosen = {e.action for _, e in run_episode(teacher, 50, episode=1)}
        chosen |= {e.action for _, e in run_episode(teacher, 50, episode=2)}
        assert len(chosen) == 1
        favourites |= chosen
    assert favourites == set(range(N_ACTIONS))


# --- determinism, settings, factory ------------------------------------------------------------

EVERYTHING = {
    "kinds": ("feedback", "advice"),
    "sparsity": 0.4,
    "delay": "lognormal",
    "error": 0.1,
    "fatigue": 0.2,
    "drift": 0.5,
    "budget": 30,
}


def test_human_teacher_is_deterministic_under_the_seed() -> None:
    teacher = HumanLikeTeacher(FakeOracle(), **EVERYTHING)
    a = run(teacher, 4, 150, seed=16)
    b = run(HumanLikeTeacher(FakeOracle(), **EVERYTHING), 4, 150, seed=16)
    again = run(teacher, 4, 150, seed=16)
    other = run(teacher, 4, 150, seed=17)
    assert a == b == again
    assert a != other
    assert all(e.time >= v.time for v, e in run_episode(teacher, 150))


def test_events_of_a_step_come_in_order_of_time() -> None:
    teacher = HumanLikeTeacher(FakeOracle(), ("feedback", "advice"), sparsity=1.0, draw="kind")
    teacher.begin_run(18)
    env = FakeEnv()
    orders = set()
    for step in range(200):
        events = teacher.react(env, view(step))
        assert [e.time for e in events] == sorted(e.time for e in events)
        orders.add(tuple(e.kind for e in events))
    assert orders == {("feedback", "advice"), ("advice", "feedback")}


def test_make_teacher_builds_the_oracle_teacher_without_human_settings() -> None:
    teacher = make_teacher(FakeOracle(), ("advice",), probability=0.05, seed=3)
    assert isinstance(teacher, OracleTeacher)
    assert teacher.kinds == ("advice",) and teacher.probability == 0.05
    assert run(teacher, 1, 400, seed=3) == run(
        OracleTeacher(FakeOracle(), "advice", 0.05), 1, 400, 3
    )


def test_make_teacher_builds_the_human_teacher_from_settings() -> None:
    human = {"error": 0.05, "budget": 20, "delay": "gamma"}
    teacher = make_teacher(FakeOracle(), ("feedback", "advice"), human=human, seed=5)
    assert isinstance(teacher, HumanLikeTeacher)
    assert teacher.model == HumanModel(error=0.05, budget=20, delay="gamma")
    assert teacher.probability == 0.5
    from_model = make_teacher(FakeOracle(), ("feedback", "advice"), human=teacher.model, seed=5)
    assert run(teacher, 2, 100) == run(from_model, 2, 100)


@pytest.mark.parametrize("key", ["fatigeu", "probability", "reaction_time"])
def test_make_teacher_names_an_unknown_setting(key: str) -> None:
    with pytest.raises(ValueError) as raised:
        make_teacher(FakeOracle(), "feedback", human={"error": 0.1, key: 0.5})
    message = str(raised.value)
    assert repr(key) in message
    assert "fatigue" in message and "budget" in message and "delay_low" in message


def test_typo_gets_a_suggestion() -> None:
    with pytest.raises(ValueError, match="did you mean 'fatigue'"):
        HumanLikeTeacher(FakeOracle(), fatigeu=0.1)


@pytest.mark.parametrize(
    "settings",
    [
        {"error": 1.5},
        {"sparsity": -0.1},
        {"delay": "normal"},
        {"delay_low": 0.9, "delay_high": 0.2},
        {"drift_strategy": "random"},
        {"budget": -1},
        {"budget": 2.5},
    ],
)
def test_invalid_settings_are_refused(settings: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(settings))):
        HumanModel(**settings)


def test_every_setting_is_documented() -> None:
    docs = HumanModel.field_docs()
    assert list(docs) == [f.name for f in fields(HumanModel)]
    assert all(len(doc) > 20 for doc in docs.values())
    assert "max_react" in docs["delay_high"]
