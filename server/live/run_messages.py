"""What a page says about the run itself (``docs/protocol.md``): reset the episode, finish the
run, and the page hidden or shown again."""

from __future__ import annotations

from typing import Literal

from server.live.wire import BrowserTime, _Message


class Reset(_Message):
    """The participant resets the current episode."""

    type: Literal["reset"]
    t: BrowserTime


class Finish(_Message):
    """The participant finishes the training run (or, in the familiarization, has understood)."""

    type: Literal["finish"]
    t: BrowserTime


class Visibility(_Message):
    """The page was hidden (another tab, the window minimised) or shown again at ``t``; sent
    where the welcome says ``pause_when_hidden``: the steps wait while the page is hidden."""

    type: Literal["visibility"]
    hidden: bool
    t: BrowserTime
