"""Frames sent, painted and dropped, and the step on screen at a time."""

from __future__ import annotations

from server.live.screen import Screen


def test_painted_dropped_and_on_screen():
    screen = Screen()
    screen.sent_frame(1, step=0, first=True, t=10.00)
    screen.sent_frame(2, step=1, first=True, t=10.07)
    screen.sent_frame(3, step=2, first=True, t=10.14)
    assert screen.painted(1, 10.05, 15.05) == [(0, 10.05)]
    # Frame 2 was never painted before frame 3: its step's time on screen shrinks to nothing.
    assert screen.painted(3, 10.20, 15.20) == [(1, 10.20), (2, 10.20)]
    assert (screen.sent, screen.shown, screen.dropped) == (3, 2, 1)
    assert screen.step_at(9.99) is None
    assert screen.step_at(10.10) == 0
    assert screen.step_at(10.25) == 2
    # A repeated report, or one for a frame counted as dropped, changes nothing.
    assert screen.painted(3, 10.30, 15.30) == []
    assert screen.painted(2, 10.30, 15.30) == []
    assert screen.all_reported


def test_a_replanned_frame_does_not_restart_the_step():
    screen = Screen()
    screen.sent_frame(1, step=0, first=True, t=0.0)
    screen.sent_frame(2, step=0, first=False, t=0.03)  # advice changed the plan
    assert screen.painted(1, 0.05, 0.05) == [(0, 0.05)]
    assert screen.painted(2, 0.08, 0.08) == []
    assert screen.first_frame(0).seq == 1


def test_closing_counts_unreported_frames_as_dropped():
    screen = Screen()
    for seq in (1, 2, 3):
        screen.sent_frame(seq, step=seq - 1, first=True, t=float(seq))
    screen.painted(1, 1.1, 1.1)
    assert not screen.all_reported
    assert screen.close() == 2
    assert (screen.shown, screen.dropped) == (1, 2)
