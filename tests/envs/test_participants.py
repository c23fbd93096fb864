"""Simulated participants: the spread between people, session fatigue, and their teachers.

Statistical checks draw a fresh seed each run and print it (set COACHABLE_TEST_SEED to repeat
one); each tolerance is about five standard errors of the estimate, so a correct model fails
with negligible probability and a wrong law (a missing factor, a spread applied twice) fails
for certain.
"""

from __future__ import annotations

import os
import secrets

import numpy as np
import pytest

from envs.teachers.human_like import HumanLikeTeacher, HumanModel, fatigued_probability
from envs.teachers.participants import Population
from tests.envs.test_teachers import FakeOracle, run, run_episode, sigma

PEOPLE = 2000


def fresh_seed() -> int:
    """COACHABLE_TEST_SEED if set, else a new seed; printed so a failure can be repeated."""
    seed = int(os.environ.get("COACHABLE_TEST_SEED") or secrets.randbits(32))
    print(f"seed {seed}")
    return seed


def crowd(population: Population, seed: int, n: int = PEOPLE) -> list:
    return [population.draw(i, seed) for i in range(n)]


def test_rates_spread_lognormally_around_the_typical_participant() -> None:
    seed = fresh_seed()
    population = Population(presses_per_second=0.8, rate_spread=0.5)
    logs = np.log([p.presses_per_second for p in crowd(population, seed)])
    # Mean of n normals: se sd/sqrt(n); sample sd: se about sd/sqrt(2n).
    assert logs.mean() == pytest.approx(np.log(0.8), abs=5 * 0.5 / np.sqrt(PEOPLE))
    assert logs.std(ddof=1) == pytest.approx(0.5, abs=5 * 0.5 / np.sqrt(2 * PEOPLE))


def test_no_spread_makes_every_participant_the_typical_one() -> None:
    seed = fresh_seed()
    population = Population(rate_spread=0, delay_spread=0, error_spread=0, drift_spread=0)
    for person in crowd(population, seed, 20):
        assert person.presses_per_second == population.presses_per_second
        assert (person.delay_low, person.delay_high) == (0.2, 0.9)
        assert (person.error, person.drift) == (population.error, population.drift)


def test_delay_window_scales_as_a_whole() -> None:
    seed = fresh_seed()
    people = crowd(Population(delay_spread=0.3), seed, 500)
    ratios = [p.delay_high / p.delay_low for p in people]
    assert ratios == pytest.approx([0.9 / 0.2] * len(people))
    logs = np.log([p.delay_low / 0.2 for p in people])
    assert logs.std(ddof=1) == pytest.approx(0.3, abs=5 * 0.3 / np.sqrt(2 * 500))
    assert len({round(p.delay_low, 9) for p in people}) == len(people)


def test_errors_and_drift_spread_but_stay_probabilities() -> None:
    seed = fresh_seed()
    people = crowd(Population(error=0.4, error_spread=1.5, drift=0.5, drift_spread=2.0), seed)
    errors = np.array([p.error for p in people])
    drifts = np.array([p.drift for p in people])
    assert errors.max() <= 1.0 and drifts.max() <= 1.0
    # With these spreads a share of people is clipped at 1: P(z > log(1/0.4) / 1.5) = 27 %.
    share = 1 - 0.7291  # Phi(0.611)
    assert np.mean(errors == 1.0) == pytest.approx(share, abs=5 * sigma(share, PEOPLE))
    # The sample median's log has standard error 1.2533 sd / sqrt(n); clipping spares it.
    for values, typical, spread in ((errors, 0.4, 1.5), (drifts, 0.5, 2.0)):
        se = 1.2533 * spread / np.sqrt(PEOPLE)
        assert np.log(np.median(values) / typical) == pytest.approx(0.0, abs=5 * se)


def test_lazy_share_of_drifting_participants() -> None:
    seed = fresh_seed()
    strategies = [p.drift_strategy for p in crowd(Population(lazy_share=0.3), seed)]
    assert set(strategies) == {"lazy", "favourite"}
    assert strategies.count("lazy") / PEOPLE == pytest.approx(0.3, abs=5 * sigma(0.3, PEOPLE))


def test_same_seed_same_people_other_seed_other_people() -> None:
    seed = fresh_seed()
    population = Population()
    assert crowd(population, seed, 5) == crowd(population, seed, 5)
    assert crowd(population, seed, 5) != crowd(population, seed + 1, 5)
    # Participant i does not depend on how many others there are.
    assert crowd(population, seed, 3) == crowd(population, seed, 5)[:3]


def test_rate_is_per_second_so_longer_steps_get_more() -> None:
    person = Population(rate_spread=0).draw(0, 0)
    assert person.probability(0.068) == pytest.approx(0.75 * 0.068)
    assert person.probability(0.8) == pytest.approx(0.6)
    assert person.probability(1.5) == 1.0
    human = person.human(0.068, session_episode=14)
    assert human["sparsity"] == pytest.approx(0.75 * 0.068)
    assert human["session_episode"] == 14
    HumanModel.from_settings(human)  # a valid teacher


def test_session_fatigue_law() -> None:
    # p * max(0.9^e * 0.95^(E + e), floor): a run that starts 10 episodes into the session.
    assert fatigued_probability(0.5, 0.1, 0.2, 0, 0.05, 10) == pytest.approx(0.5 * 0.95**10)
    assert fatigued_probability(0.5, 0.1, 0.2, 2, 0.05, 10) == pytest.approx(
        0.5 * 0.9**2 * 0.95**12
    )
    assert fatigued_probability(0.5, 0.1, 0.2, 2, 0.05, 100) == pytest.approx(0.1)
    assert fatigued_probability(0.5, 0.1, 0.2, 3) == fatigued_probability(0.5, 0.1, 0.2, 3, 0.0, 9)


def test_later_in_the_session_a_participant_interacts_less() -> None:
    seed = fresh_seed()
    steps = 4000
    person = Population(session_fatigue=0.05, fatigue=0.0).draw(0, seed)
    rates = []
    for start in (0, 7, 14):
        teacher = HumanLikeTeacher(FakeOracle(), **person.human(0.5, session_episode=start))
        events = run(teacher, 1, steps, seed=seed)[0]
        rates.append(len(events) / steps)
    p0 = person.probability(0.5)
    for start, rate in zip((0, 7, 14), rates, strict=True):
        expected = max(p0 * 0.95**start, p0 * 0.2)
        assert rate == pytest.approx(expected, abs=5 * sigma(expected, steps))
    assert rates[0] > rates[1] > rates[2]


def test_a_participant_teacher_presses_within_their_own_delay_window() -> None:
    seed = fresh_seed()
    for person in crowd(Population(delay_spread=0.4), seed, 5):
        teacher = HumanLikeTeacher(FakeOracle(), seed=seed, **person.human(0.1))
        delays = np.array([e.time - v.time for v, e in run_episode(teacher, 1500)])
        assert delays.size > 0
        assert delays.min() >= person.delay_low and delays.max() <= person.delay_high
        # Uniform: the mean is the window's middle (sd (high - low) / sqrt(12 n)).
        se = (person.delay_high - person.delay_low) / np.sqrt(12 * delays.size)
        middle = (person.delay_low + person.delay_high) / 2
        assert delays.mean() == pytest.approx(middle, abs=5 * se)


def test_unknown_population_setting_is_named() -> None:
    with pytest.raises(ValueError, match="'rate_sprad'.*did you mean 'rate_spread'"):
        Population.from_settings({"rate_sprad": 0.3})
    with pytest.raises(ValueError, match="lazy_share must lie in"):
        Population(lazy_share=1.5)


def test_feedback_may_slip_more_often_than_advice() -> None:
    seed = fresh_seed()
    n = 10_000
    for kind, expected in (("feedback", 0.3), ("advice", 0.05)):
        teacher = HumanLikeTeacher(
            FakeOracle(), kinds=kind, sparsity=1.0, error=0.05, feedback_error=0.3, seed=seed
        )
        pairs = run_episode(teacher, n)
        if kind == "feedback":
            truth = [1 if v.planned_action == v.state % 4 else -1 for v, _ in pairs]
            wrong = np.mean([e.value != t for (_, e), t in zip(pairs, truth, strict=True)])
        else:
            wrong = np.mean([e.action != v.state % 4 for v, e in pairs])
        assert wrong == pytest.approx(expected, abs=5 * sigma(expected, n))
    person = Population(error=0.01, feedback_error=0.02).draw(0, seed)
    assert person.feedback_error == pytest.approx(2 * person.error)
    assert person.human(0.1)["feedback_error"] == person.feedback_error
    assert "feedback_error" not in Population().draw(0, seed).human(0.1)
