"""B-Pref's scripted preference teachers: each rule on clips of known returns."""

import numpy as np
import pytest

from agents.preferences import Answer, Clip, Query
from envs.teachers.human_like import HumanModel
from envs.teachers.preference_teachers import (
    HumanLikePreferences,
    PreferenceTeacher,
    make_preference_teacher,
    mountain_car_potential,
)


def clip(rewards, first=0):
    n = len(rewards)
    return Clip(
        0,
        first,
        first + n - 1,
        np.zeros((n, 1)),
        np.zeros(n, int),
        np.asarray(rewards, float),
        (None,) * (n + 1),
    )


def ask(teacher, left, right):
    return teacher.answer(None, Query(0, clip(left), clip(right, first=10))).answer


def test_oracle_prefers_the_higher_return():
    teacher = PreferenceTeacher("oracle")
    assert ask(teacher, [1, 2], [1, 1]) is Answer.LEFT
    assert ask(teacher, [0, 0], [0, 1]) is Answer.RIGHT
    assert ask(teacher, [1, 0], [0, 1]) is Answer.EQUAL


def test_stoch_is_boltzmann_rational():
    seed = int(np.random.SeedSequence().entropy % 2**31)
    print("seed", seed)
    rational = PreferenceTeacher("stoch", beta=50.0, seed=seed)
    assert all(ask(rational, [1], [0]) is Answer.LEFT for _ in range(50))
    teacher = PreferenceTeacher("stoch", beta=1.0, seed=seed)
    lefts = np.mean([ask(teacher, [1], [0]) is Answer.LEFT for _ in range(4000)])
    # sigmoid(1) = 0.731; 4000 draws have a standard error of 0.007.
    assert lefts == pytest.approx(1 / (1 + np.exp(-1)), abs=0.03)


def test_mistake_flips_with_epsilon():
    always = PreferenceTeacher("mistake", epsilon=1.0, seed=0)
    assert ask(always, [1], [0]) is Answer.RIGHT and ask(always, [0], [1]) is Answer.LEFT
    never = PreferenceTeacher("mistake", epsilon=0.0, seed=0)
    assert ask(never, [1], [0]) is Answer.LEFT


def test_skip_cannot_tell_when_both_returns_are_low():
    teacher = PreferenceTeacher("skip", skip=0.3)
    assert ask(teacher, [10], [0]) is Answer.LEFT  # the range seen is now 0..10
    assert ask(teacher, [2], [1]) is Answer.CANT_TELL
    assert ask(teacher, [4], [1]) is Answer.LEFT


def test_equal_below_a_return_difference():
    teacher = PreferenceTeacher("equal", equal=0.1)
    assert ask(teacher, [10], [0]) is Answer.LEFT
    assert ask(teacher, [5.5], [5]) is Answer.EQUAL
    assert ask(teacher, [6.5], [5]) is Answer.LEFT


def test_myopic_weighs_later_steps_more():
    assert ask(PreferenceTeacher("oracle"), [3, 0], [0, 2.9]) is Answer.LEFT
    assert ask(PreferenceTeacher("myopic", gamma=0.9), [3, 0], [0, 2.9]) is Answer.RIGHT


def test_human_like_preferences_are_late_slip_and_keep_a_budget():
    model = HumanModel(delay_low=0.3, delay_high=0.6, budget=2, error=1.0)
    teacher = HumanLikePreferences(PreferenceTeacher("oracle", answer_seconds=1.0), model, 0)
    teacher.begin_episode(0)
    replies = [teacher.answer(None, Query(i, clip([1]), clip([0], 5))) for i in range(3)]
    assert [r.answer for r in replies] == [Answer.RIGHT, Answer.RIGHT, None]
    assert all(1.3 <= r.seconds <= 1.6 for r in replies)
    teacher.begin_episode(1)
    assert teacher.answer(None, Query(3, clip([1]), clip([0], 5))).answer is Answer.RIGHT


def test_mountain_car_shaping_and_settings_errors():
    gained = mountain_car_potential(None, [0.5, 0.0]) - mountain_car_potential(None, [-0.5, 0.0])
    assert gained == pytest.approx(100.0)
    with pytest.raises(ValueError, match="did you mean 'beta'"):
        make_preference_teacher("mountain_car", {"betta": 2})
    with pytest.raises(ValueError, match="rule must be one of"):
        make_preference_teacher("mountain_car", {"rule": "best"})
