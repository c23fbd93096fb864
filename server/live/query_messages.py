"""The live protocol's preference messages (``docs/protocol.md``): a query of two clips named
by the frames the page was sent, the page's answer, and the queries closed at a run's end."""

from __future__ import annotations

from typing import Literal

from server.live.wire import BrowserTime, EventId, Seq, _Message


class Answer(_Message):
    """The answer to preference query ``query``, given at ``t``: the left or the right clip
    was better, both were equally good, or the participant can't tell."""

    type: Literal["answer"]
    id: EventId
    query: Seq
    answer: Literal["left", "right", "equal", "cant_tell"]
    t: BrowserTime
    shown: BrowserTime
    """When the query appeared on the page (its response time is ``t - shown``)."""


class Frames(_Message):
    """The page lacks frames of preference query ``query`` (it reloaded since they were sent):
    the server sends them again, each as a binary ``clip_frame`` message."""

    type: Literal["frames"]
    query: Seq


class ClipFrame(_Message):
    """The JSON header of a binary ``clip_frame`` message: frame ``seq`` sent again for the
    clips of query ``query``, to be kept, not painted."""

    type: Literal["clip_frame"] = "clip_frame"
    seq: int
    query: int


class ClipRef(_Message):
    """A clip of a preference query: steps ``first`` to ``last`` of the run's episode
    ``episode`` (counted from 0), played from the frames ``frames`` (sequence numbers the page
    was sent, one per step, and the frame after the last step when there is one)."""

    episode: int
    first: int
    last: int
    frames: tuple[int, ...]


class QueryMessage(_Message):
    """A preference query: which of two clips of the agent's recent behaviour was better.

    Shown ``when`` the condition says (``between`` episodes, beside the episode that goes on,
    or in the next ``countdown``); the episodes go on while it waits for its ``answer``."""

    type: Literal["query"] = "query"
    id: int
    when: Literal["between", "countdown"]
    left: ClipRef
    right: ClipRef
    step_wait_ms: int
    """The pace at which the page loops the clips (the env's step wait)."""
    t: float
    """When the server sent the query, ms on its clock."""


class QueryClosed(_Message):
    """The preference queries ``ids`` will not be answered any more (their run ended)."""

    type: Literal["query_closed"] = "query_closed"
    ids: tuple[int, ...]
