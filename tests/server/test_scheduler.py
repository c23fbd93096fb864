"""The deadline schedule: absolute deadlines, no drift, overruns re-anchor."""

from __future__ import annotations

import pytest

from server.live.scheduler import DeadlineSchedule, lateness_summary


def test_deadlines_are_absolute_and_late_steps_do_not_push_later_ones():
    schedule = DeadlineSchedule(step_wait=0.068, anchor=100.0)
    for k in range(1000):
        schedule.sent(k, schedule.due(k) + 0.003)  # every frame 3 ms late
    assert schedule.due(1000) == pytest.approx(168.0, abs=1e-9)  # 100 + 1000 * 0.068
    assert schedule.lateness == pytest.approx([0.003] * 1000)
    assert schedule.reanchors == 0


def test_an_overrun_longer_than_a_step_reanchors():
    schedule = DeadlineSchedule(step_wait=0.068, anchor=0.0)
    late = schedule.sent(5, 0.340 + 0.1)  # due at 5 * 0.068 = 0.34, sent 100 ms late
    assert late == pytest.approx(0.1)
    assert schedule.reanchors == 1
    assert schedule.due(5) == pytest.approx(0.44)
    assert schedule.due(6) == pytest.approx(0.508)


def test_lateness_summary_in_milliseconds():
    summary = lateness_summary([0.001, 0.002, 0.003])
    assert summary["p50"] == pytest.approx(2.0)
    assert summary["p99"] == pytest.approx(2.98)  # 1 + 0.99 * (3 - 1)
    assert summary["max"] == pytest.approx(3.0)
