"""The live protocol between a participant's page and the server (``docs/protocol.md``).

Control messages are JSON objects with a ``type``; frames are binary WebSocket messages: a
4-byte big-endian header length, the JSON header, then the PNG. Times on the wire are
milliseconds since the Unix epoch, each on its sender's clock (the browser's
``performance.timeOrigin + event.timeStamp``; the server's own clock).
"""

from __future__ import annotations

import json
import struct
from enum import StrEnum
from typing import Annotated, Any, Literal

from pydantic import Field, TypeAdapter, ValidationError

from agents.refusal import Refusal
from server.live.query_messages import Answer, ClipRef, Frames, QueryClosed, QueryMessage
from server.live.run_messages import Finish, Reset, Visibility
from server.live.wire import (
    BROWSER_TIME_MAX,
    MAX_SAFE_INTEGER,
    PRINTABLE,
    BrowserTime,
    EventId,
    Seq,
    _Message,
)

PROTOCOL_VERSION = 1

CLOSE_NORMAL = 1000
CLOSE_POLICY = 1008
"""WebSocket close code for a page that broke the protocol or may not train now."""
CLOSE_TOO_BIG = 1009
CLOSE_REPLACED = 4001
"""Another page of the same participant took over."""


class Fatal(StrEnum):
    """``error.code`` values after which the page stops training: it shows the message (or
    reloads), and does not reconnect. Every other code refuses one message (``Refusal``)."""

    REPLACED = "replaced"
    UNKNOWN_TOKEN = "unknown_token"
    NOT_TRAINING = "not_training"
    WORKER_FAILED = "worker_failed"
    SERVER_ERROR = "server_error"
    STORAGE_BUSY = "storage_busy"
    """Without a ``ref``; with one, the event is kept and acknowledged once stored."""
    STORAGE_FAILED = "storage_failed"
    """As ``storage_busy``."""


class Closing(StrEnum):
    """``error.code`` values of a socket that never got a valid hello: it closes with 1008."""

    NO_HELLO = "no_hello"
    NOT_HELLO = "not_hello"


ErrorCode = Refusal | Fatal | Closing
"""Every ``error.code`` the server sends."""

__all__ = [
    "BROWSER_TIME_MAX",
    "MAX_SAFE_INTEGER",
    "PRINTABLE",
    "Answer",
    "BrowserTime",
    "ClipRef",
    "EventId",
    "Frames",
    "QueryClosed",
    "QueryMessage",
    "Seq",
]


# -- browser -> server ---------------------------------------------------------------------------


class Hello(_Message):
    """The first message of a page: who it is. ``resume`` after a reconnect, with the last frame."""

    type: Literal["hello"]
    token: Annotated[str, Field(min_length=16, max_length=128, pattern=PRINTABLE)]
    resume: bool = False
    last_seq: Seq | None = None


class Pong(_Message):
    """The answer to a clock-sync ping, sent at once: the browser's clock when it answered."""

    type: Literal["pong"]
    id: Seq
    t: BrowserTime


class Shown(_Message):
    """Frame ``seq`` was painted at ``t`` (inside ``requestAnimationFrame``)."""

    type: Literal["shown"]
    seq: Seq
    t: BrowserTime


class Feedback(_Message):
    """Good (+1) or bad (-1) feedback, pressed at ``t`` while frame ``frame`` was on screen."""

    type: Literal["feedback"]
    id: EventId
    value: Literal[1, -1]
    t: BrowserTime
    frame: Seq | None = None


class Advice(_Message):
    """Advice of ``action`` (an index into the env's actions), pressed at ``t``."""

    type: Literal["advice"]
    id: EventId
    action: Annotated[int, Field(ge=0, le=MAX_SAFE_INTEGER)]
    t: BrowserTime
    frame: Seq | None = None


class Veto(_Message):
    """A veto of the planned step, pressed at ``t``."""

    type: Literal["veto"]
    id: EventId
    t: BrowserTime
    frame: Seq | None = None


AnyBrowserMessage = (
    Hello | Pong | Shown | Feedback | Advice | Veto | Answer | Frames | Reset | Finish | Visibility
)
BrowserMessage = Annotated[AnyBrowserMessage, Field(discriminator="type")]
InteractionMessage = Feedback | Advice | Veto
EventMessage = Feedback | Advice | Veto | Answer | Frames | Reset | Finish | Visibility
"""What a participant does (a key press, a click, a change of tab): counted against the event
rate limit."""
BROWSER_TYPES = (
    "hello",
    "pong",
    "shown",
    "feedback",
    "advice",
    "veto",
    "answer",
    "frames",
    "reset",
    "finish",
    "visibility",
)

_browser = TypeAdapter(BrowserMessage)


class ProtocolError(ValueError):
    """A message that breaks the protocol; ``code`` names the problem for the page."""

    def __init__(self, code: Refusal | Closing, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def _quoted(value: Any, limit: int = 40) -> str:
    """``value`` as the error message quotes it: its repr, cut to ``limit`` characters, so a
    refusal never echoes a large payload back."""
    try:
        text = repr(value)
    except RecursionError:
        text = "<nested too deeply>"
    return text if len(text) <= limit else text[: limit - 1] + "…"


def parse_browser_message(text: str) -> AnyBrowserMessage:
    """A browser message from its JSON text; ProtocolError says what is wrong with it."""
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        # ValueError covers syntax errors and integers longer than Python converts (4300
        # digits); RecursionError, nesting deeper than the parser goes.
        raise ProtocolError(Refusal.BAD_JSON, "the message is not valid JSON") from None
    if not isinstance(data, dict):
        raise ProtocolError(Refusal.BAD_MESSAGE, "a message must be a JSON object with a 'type'")
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in BROWSER_TYPES:
        known = ", ".join(BROWSER_TYPES)
        raise ProtocolError(
            Refusal.UNKNOWN_TYPE, f"unknown message type {_quoted(kind)}; expected one of {known}"
        )
    if kind == "feedback" and type(data.get("value")) is bool:
        raise ProtocolError(Refusal.BAD_MESSAGE, "feedback: value must be the number 1 or -1")
    try:
        return _browser.validate_python(data)
    except ValidationError as err:
        first = err.errors(include_input=False, include_url=False)[0]
        where = ".".join(str(p) for p in first["loc"][1:]) or "message"
        where = where if len(where) <= 40 else _quoted(where)
        raise ProtocolError(Refusal.BAD_MESSAGE, f"{kind}: {where}: {first['msg']}") from None


# -- server -> browser ---------------------------------------------------------------------------


class ActionButton(_Message):
    """One action as the page shows it."""

    index: int
    name: str
    label: dict[str, str]
    glyph: str
    icon: str
    keys: tuple[str, ...]
    noop: bool


class Welcome(_Message):
    """The answer to hello: the condition's controls and pacing, and whether this is a resume."""

    type: Literal["welcome"] = "welcome"
    protocol: int = PROTOCOL_VERSION
    participant: str
    """The participant's anonymous code."""
    env: str
    title: dict[str, str]
    kinds: tuple[str, ...]
    """What the participant may send: feedback, advice, veto."""
    actions: tuple[ActionButton, ...]
    feedback_keys: dict[str, tuple[str, ...]]
    step_wait_ms: int
    interaction_limit: int | None
    episodes: int
    runs: int
    familiarization: bool
    resettable: bool
    stoppable: bool
    resumed: bool
    t: float
    """The server's clock, ms."""
    playout_max_ms: int | None
    """The most the page's playout buffer delays a frame, ms; None: no buffer, every frame is
    painted as soon as it is decoded."""
    pause_when_hidden: bool = False
    """The page says ``visibility`` when it is hidden or shown: the steps wait while hidden."""


class Ping(_Message):
    """Clock-sync ping: answer at once with a pong carrying the same id."""

    type: Literal["ping"] = "ping"
    id: int
    t: float


class RunStart(_Message):
    """A familiarization or training run begins."""

    type: Literal["run_start"] = "run_start"
    phase: Literal["familiarization", "training"]
    run: int
    runs: int
    episodes: int
    episodes_done: int


class Countdown(_Message):
    """A pause before the next episode, ending at server time ``ends_at`` (ms)."""

    type: Literal["countdown"] = "countdown"
    seconds: float
    ends_at: float
    episode: int
    """The number (1..n) of the episode that follows."""


class EpisodeEnd(_Message):
    """An episode is over."""

    type: Literal["episode_end"] = "episode_end"
    phase: Literal["familiarization", "training"]
    run: int
    episode: int
    episodes: int
    outcome: str
    ret: float
    steps: int
    success: bool | None
    counted: bool


class RunEnd(_Message):
    """A run is over; ``more`` tells whether another run of this condition follows."""

    type: Literal["run_end"] = "run_end"
    phase: Literal["familiarization", "training"]
    run: int
    runs: int
    episodes_done: int
    finished_early: bool
    more: bool


class TrainingEnd(_Message):
    """Every run of the condition is done; the participant's flow moves to ``page``."""

    type: Literal["training_end"] = "training_end"
    page: int


class Ack(_Message):
    """An interaction was accepted and committed."""

    type: Literal["ack"] = "ack"
    id: str
    kind: str
    step: int
    interactions_left: int | None
    credited: tuple[tuple[int, float], ...] = ()
    planned: int | None = None


class ErrorMessage(_Message):
    """Something the page sent was refused, or the session cannot go on; nothing was changed."""

    type: Literal["error"] = "error"
    code: ErrorCode
    message: str
    ref: str | None = None
    """The id of the refused event, when there is one."""


class FrameHeader(_Message):
    """The JSON header of a binary frame message."""

    type: Literal["frame"] = "frame"
    seq: int
    phase: Literal["familiarization", "training"]
    run: int
    runs: int
    episode: int
    episodes: int
    step: int
    planned: int | None
    overlay: dict[str, Any] | None
    """Where and what the page draws for the plan; None: the env has no overlay of its own,
    and the page names the planned action beside the picture and lights its button."""
    interactions_left: int | None
    observation: tuple[float, ...]
    """The state shown, for simulated participants and the researcher's live view."""
    t: float
    """When the server sent the frame, ms on its clock."""


def encode_frame(header: FrameHeader, png: bytes) -> bytes:
    """A binary frame message: header length, JSON header, PNG."""
    head = header.model_dump_json().encode()
    return struct.pack(">I", len(head)) + head + png


def decode_frame(data: bytes) -> tuple[dict[str, Any], bytes]:
    """The header (as a dict) and the PNG of a binary frame message."""
    if len(data) < 4:
        raise ValueError("a frame message is at least 4 bytes long")
    (n,) = struct.unpack(">I", data[:4])
    if 4 + n > len(data):
        raise ValueError(f"frame header of {n} bytes does not fit a {len(data)}-byte message")
    return json.loads(data[4 : 4 + n]), data[4 + n :]


ServerMessage = (
    Welcome
    | Ping
    | RunStart
    | Countdown
    | EpisodeEnd
    | RunEnd
    | TrainingEnd
    | QueryMessage
    | QueryClosed
    | Ack
    | ErrorMessage
)
