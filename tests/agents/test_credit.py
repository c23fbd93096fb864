"""Credit of feedback to the actions on screen before it (thesis 3.2.2), computed by hand."""

import numpy as np
import pytest

from agents.credit import CreditWindow, last_k_credit, uniform_credit

# Four actions, each on screen for 0.3 s.
TIMELINE = [(0.0, 0.3), (0.3, 0.6), (0.6, 0.9), (0.9, 1.2)]


def test_uniform_credit_of_a_timeline():
    # Feedback at 1.1 s judged what was on screen in [1.1 - 0.9, 1.1 - 0.2] = [0.2, 0.9], a
    # window of 0.7 s: action 0 only from 0.2 to 0.3, actions 1 and 2 fully, action 3 not at all.
    weights = uniform_credit(TIMELINE, 1.1, min_react=0.2, max_react=0.9)
    assert weights == pytest.approx([0.1 / 0.7, 0.3 / 0.7, 0.3 / 0.7, 0.0])
    assert weights.sum() == pytest.approx(1.0)


def test_uniform_credit_cuts_both_ends_of_the_window():
    # Window [0.1, 0.8]: action 0 from 0.1 to 0.3, action 2 from 0.6 to 0.8.
    weights = uniform_credit(TIMELINE, 1.0, min_react=0.2, max_react=0.9)
    assert weights == pytest.approx([0.2 / 0.7, 0.3 / 0.7, 0.2 / 0.7, 0.0])


def test_uniform_credit_early_in_an_episode_sums_to_less_than_one():
    # Window [-0.4, 0.3]: only action 0 was on screen, for 0.3 of the 0.7 s.
    weights = uniform_credit(TIMELINE, 0.5, min_react=0.2, max_react=0.9)
    assert weights == pytest.approx([0.3 / 0.7, 0.0, 0.0, 0.0])


def test_uniform_credit_rejects_an_empty_reaction_window():
    with pytest.raises(ValueError, match="min_react < max_react"):
        uniform_credit(TIMELINE, 1.0, min_react=0.9, max_react=0.2)


def test_last_k_credit():
    assert last_k_credit(7, 5) == pytest.approx([0, 0, 0.2, 0.2, 0.2, 0.2, 0.2])
    assert last_k_credit(3, 1) == pytest.approx([0, 0, 1.0])
    # Fewer actions than k: each keeps its 1/k share.
    assert last_k_credit(2, 5) == pytest.approx([0.2, 0.2])


def _phi(i: int) -> np.ndarray:
    return np.array([float(i), 1.0])


def test_window_credits_the_timeline_with_the_open_current_action():
    window = CreditWindow("uniform", min_react=0.2, max_react=0.9)
    for step, (start, _) in enumerate(TIMELINE):
        window.shown(step, _phi(step), action=step % 2, t=start)
    credited = window.credit(1.1)
    assert [(s, a) for s, _, a, _ in credited] == [(0, 0), (1, 1), (2, 0)]
    assert [w for *_, w in credited] == pytest.approx([1 / 7, 3 / 7, 3 / 7])
    assert np.array_equal(credited[1][1], _phi(1))
    # Later feedback: window [0.6, 1.3]; action 3 is still on screen, so its time runs to 1.5.
    credited = window.credit(1.5)
    assert [s for s, *_ in credited] == [2, 3]
    assert [w for *_, w in credited] == pytest.approx([3 / 7, 4 / 7])


def test_window_end_closes_the_current_action():
    window = CreditWindow("uniform", min_react=0.2, max_react=0.9)
    window.shown(0, _phi(0), 0, t=0.0)
    window.end(0.3)  # the episode ended, the screen shows something else
    # Window [0.1, 0.8]: action 0 was on screen from 0.1 to 0.3 only.
    assert [w for *_, w in window.credit(1.0)] == pytest.approx([0.2 / 0.7])


def test_window_last_k_credits_the_last_five_actions():
    window = CreditWindow("last_k", k=5)
    for step in range(7):
        window.shown(step, _phi(step), 1, t=0.068 * step)
    credited = window.credit(0.068 * 6 + 0.01)
    assert [s for s, *_ in credited] == [2, 3, 4, 5, 6]
    assert [w for *_, w in credited] == pytest.approx([0.2] * 5)


def test_window_last_action_only():
    window = CreditWindow("last_k", k=1)
    window.shown(0, _phi(0), 2, t=0.0)
    window.shown(1, _phi(1), 3, t=0.5)
    assert [(s, a, w) for s, _, a, w in window.credit(0.7)] == [(1, 3, 1.0)]


@pytest.mark.parametrize(
    ("rule", "bound"),
    # Uniform: actions that left the screen within max_react (0.9 s / 0.068 s), plus the
    # current one and the one whose end lies at the horizon. last_k: k.
    [("uniform", int(np.ceil(0.9 / 0.068)) + 2), ("last_k", 5)],
)
def test_window_forgets_and_stays_bounded(rule, bound):
    window = CreditWindow(rule, min_react=0.2, max_react=0.9, k=5)
    sizes = []
    for step in range(10_000):
        t = 0.068 * step
        window.shown(step, _phi(step), step % 3, t)
        if step % 7 == 0:
            window.credit(t + 0.03)
        sizes.append(len(window))
    assert max(sizes) <= bound
    # What it kept still gives the full credit, to the most recent steps.
    credited = window.credit(0.068 * 9_999 + 0.03)
    assert sum(w for *_, w in credited) == pytest.approx(1.0)
    assert min(s for s, *_ in credited) > 9_999 - bound


def test_window_reset_forgets_everything():
    window = CreditWindow("uniform")
    window.shown(0, _phi(0), 0, t=0.0)
    window.reset()
    assert len(window) == 0
    assert window.credit(0.5) == []


def test_window_rejects_unknown_rules():
    with pytest.raises(ValueError, match="'uniform' or 'last_k'"):
        CreditWindow("gaussian")


def test_revise_moves_a_steps_start_and_the_end_of_the_step_before():
    w = CreditWindow("uniform", min_react=0.2, max_react=0.9)
    phi = np.zeros(1)
    for step, t in enumerate((0.0, 0.1, 0.2)):
        w.shown(step, phi, 0, t)
    assert w.revise(1, 0.15)  # step 1 was painted at 0.15, not 0.1
    assert not w.revise(7, 0.3)  # never shown: nothing changes
    credited = w.credit(1.0)  # judges [0.1, 0.8]
    assert [(s, round(x, 9)) for s, _, _, x in credited] == [
        (0, round(0.05 / 0.7, 9)),
        (1, round(0.05 / 0.7, 9)),
        (2, round(0.6 / 0.7, 9)),
    ]


@pytest.mark.parametrize("rule", ["uniform", "last_k"])
def test_retain_keeps_steps_for_feedback_stamped_before_the_latest_frame(rule):
    phi = np.zeros(1)
    plain, kept = CreditWindow(rule, k=2), CreditWindow(rule, k=2).retaining(5.0)
    for w in (plain, kept):
        for step in range(40):  # 0.1 s each, 0.0 .. 4.0
            w.shown(step, phi, 0, step * 0.1)
    # A press stamped at 1.0 arrives after the frame of 3.9 went out.
    assert plain.credit(1.0) == []
    steps = [s for s, *_ in kept.credit(1.0)]
    assert steps == ([1, 2, 3, 4, 5, 6, 7] if rule == "uniform" else [9, 10])
    for step in range(40, 200):
        kept.shown(step, phi, 0, step * 0.1)
    # Bounded by time, not by the episode: (0.9 + 5.0) s of 0.1 s steps, and the current one.
    assert len(kept) <= 61
