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


def test_steps_not_painted_when_an_event_was_stamped_are_unseen():
    screen = Screen()
    for seq, (step, first) in enumerate(
        [(0, True), (1, True), (1, False), (2, True), (3, True)], 1
    ):
        screen.sent_frame(seq, step, first, t=seq * 0.1)
    screen.painted(1, 0.15, 10.15)
    screen.painted(2, 0.25, 10.25)
    # Pressed while frame 2 (step 1) was on screen: steps 2 and 3 were not yet painted.
    assert screen.unseen(2) == [2, 3]
    # Frame 4 (step 2) painted later: when the page showed frame 4, only step 3 was unseen.
    screen.painted(4, 0.45, 10.45)
    assert screen.unseen(4) == [3]
    assert screen.unseen(2) == [3]  # painted frames have a measured start of their own
    # No frame named: every first frame not reported painted.
    assert screen.unseen(None) == [3]
