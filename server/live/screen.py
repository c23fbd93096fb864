"""What one episode put on a participant's screen: frames sent, painted, dropped.

The page reports the time it painted each frame. A frame that was never painted before a
newer one was (the browser skips frames that arrive within one display refresh, or the network
delivered them together) counts as dropped. The first frame of each step starts that step's
time on screen, which TAMER's credit assignment uses; a later frame of the same step only
changes the drawn plan (advice, a veto) or repeats the step after a reconnect.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass
class FrameRecord:
    """One frame sent: its step, and when it was sent and painted (server seconds)."""

    seq: int
    step: int
    first: bool
    """True for the step's first frame."""
    t_sent: float
    t_shown: float | None = None
    t_browser: float | None = None
    dropped: bool = False


class Screen:
    """The frames of one episode and what became of them."""

    def __init__(self) -> None:
        self.frames: dict[int, FrameRecord] = {}
        self._first: dict[int, FrameRecord] = {}
        self._unpainted: deque[int] = deque()
        self.starts: dict[int, tuple[float, float]] = {}
        """Step -> when it started to be on screen, on the server's and the browser's clock."""
        self.sent = 0
        self.shown = 0
        self.dropped = 0

    def sent_frame(self, seq: int, step: int, first: bool, t: float) -> FrameRecord:
        """Frame ``seq`` of ``step`` went out at ``t``."""
        frame = FrameRecord(seq, step, first, t)
        self.frames[seq] = frame
        if first:
            self._first[step] = frame
        self._unpainted.append(seq)
        self.sent += 1
        return frame

    def painted(self, seq: int, t_server: float, t_browser: float) -> list[tuple[int, float]]:
        """Frame ``seq`` was painted at ``t_server`` (``t_browser`` on the browser's clock).

        Returns the (step, time) pairs at which steps started to be on screen: the step of this
        frame if it is the step's first, and the steps of earlier first frames that were never
        painted (their time on screen shrinks to nothing at ``t_server``). Repeated reports of
        one frame, and reports of frames already counted as dropped, return nothing.
        """
        frame = self.frames.get(seq)
        if frame is None or frame.t_shown is not None or frame.dropped:
            return []
        starts = []
        while self._unpainted and self._unpainted[0] < seq:
            skipped = self.frames[self._unpainted.popleft()]
            skipped.dropped = True
            self.dropped += 1
            if skipped.first:
                starts.append((skipped.step, t_server))
                self.starts[skipped.step] = (t_server, t_browser)
        if self._unpainted and self._unpainted[0] == seq:
            self._unpainted.popleft()
        frame.t_shown, frame.t_browser = t_server, t_browser
        self.shown += 1
        if frame.first:
            starts.append((frame.step, t_server))
            self.starts[frame.step] = (t_server, t_browser)
        return starts

    def starts_since(self, t_browser: float) -> list[tuple[int, float]]:
        """(step, browser time) of the steps that started to be on screen from ``t_browser``
        on, and of the one on screen then, oldest first."""
        since = []
        for step, (_, browser) in reversed(self.starts.items()):  # newest first
            since.append((step, browser))
            if browser < t_browser:
                break
        return since[::-1]

    def unseen(self, seq: int | None) -> list[int]:
        """Steps the page could not have had on screen when it showed frame ``seq``.

        The first frames sent after ``seq`` (any frame when ``seq`` is None) that are not
        reported painted yet: the page reports a paint before any event it stamps later, so an
        event's credit must not reach them, whatever their predicted time on screen.
        """
        steps = []
        for frame in reversed(self.frames.values()):  # newest first
            if seq is not None and frame.seq <= seq:
                break
            if frame.first and frame.t_shown is None and not frame.dropped:
                steps.append(frame.step)
        return steps[::-1]

    def first_frame(self, step: int) -> FrameRecord | None:
        """The first frame of ``step``."""
        return self._first.get(step)

    def step_at(self, t: float) -> int | None:
        """The step on screen at server time ``t`` by the painted frames (None: none yet)."""
        for frame in reversed(self.frames.values()):  # newest first
            if frame.t_shown is not None and frame.t_shown <= t:
                return frame.step
        return None

    @property
    def all_reported(self) -> bool:
        """True when every frame sent was painted or dropped."""
        return not self._unpainted

    def close(self) -> int:
        """The episode is over: frames never reported count as dropped; returns how many."""
        n = len(self._unpainted)
        for seq in self._unpainted:
            self.frames[seq].dropped = True
        self._unpainted.clear()
        self.dropped += n
        return n
