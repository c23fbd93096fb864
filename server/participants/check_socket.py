"""The pre-session check's WebSocket, ``/ws/check``: pings, a few seconds of frames, the outcome.

The page of a participant on the check page connects and says hello with their token (as on
``/ws/live``). The server then pings it every ``PING_INTERVAL_S`` (the page answers each at once
with its clock), answers the page's own pings with its clock, and after ``PING_LEAD_S`` sends
the frames of the study's first condition at its step wait: fresh frames of its env stepped
with random actions, no agent and no live session. The page reports each paint; a moment after
the last frame the server asks for the page's report (its refresh rate and its own view of the
round trip and the offset), reckons the figures (``server.participants.check``), stores them
with the outcome, and moves the participant on or screens them out.

Page to server, JSON text: ``hello {token}``, ``pong {id, t}``, ``ping {id, t}``,
``shown {seq, t}``, ``report {refresh_hz, rtt_ms, offset_ms}`` (times in ms, page clock).
Server to page: ``welcome {frames, step_wait_ms, seconds, t}``, ``ping {id, t}``,
``pong {id, t, echo}``, binary frames as on ``/ws/live`` (4-byte length, JSON header
``{seq, t, due}``, PNG), ``report_due``, ``result {passed, failed, figures}``, and
``error {code, message}`` before a close with 1008.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import secrets
import struct
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError
from sqlalchemy.orm import Session
from starlette.websockets import WebSocket, WebSocketDisconnect

from envs import EnvSpec, make_env
from envs.frames import FrameEncoder
from server.db.engine import StorageError
from server.db.models import Participant, Study
from server.live.clock import ClockSync
from server.live.protocol import (
    CLOSE_NORMAL,
    CLOSE_POLICY,
    BrowserTime,
    Hello,
    Pong,
    Seq,
    Shown,
)
from server.participants.check import (
    PAINT_GRACE_S,
    PING_INTERVAL_S,
    PING_LEAD_S,
    CheckFigures,
    CheckLimits,
    CheckRecord,
    Paint,
    SentFrame,
    figures_of,
    participant_check,
    screen_out_unfit,
)
from server.participants.check_claim import CLAIM_MARGIN_S, claim_check, release_check
from server.participants.service import advance, current_page, participant_by_token
from server.studies.service import condition_env

REPORT_WAIT_S = 5.0
"""Seconds the page has for its report once asked."""
PAGE_PINGS = 50
"""The most pings a page may send."""
MESSAGE_BYTES = 4096
"""The longest message a check page sends (its messages are a few dozen bytes)."""


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class PagePing(_Message):
    """The page's own ping: the server answers with its clock and ``t`` echoed."""

    type: Literal["ping"]
    id: Seq
    t: BrowserTime


class Report(_Message):
    """What only the page can tell: its display's refresh rate, and its own figures."""

    type: Literal["report"]
    refresh_hz: Annotated[float, Field(gt=0, le=1000)] | None
    rtt_ms: Annotated[float, Field(ge=0, le=600_000)] | None = None
    offset_ms: Annotated[float, Field(ge=-1e14, le=1e14)] | None = None


CheckMessage = Annotated[Hello | Pong | PagePing | Shown | Report, Field(discriminator="type")]
_messages: TypeAdapter[Any] = TypeAdapter(CheckMessage)


class CheckRefusal(Exception):
    """A socket the check does not serve; ``code`` goes back to the page before the close."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def parse(text: str | None) -> Any:
    """A page's message; CheckRefusal ``bad_message`` naming what is wrong."""
    if text is None or len(text) > MESSAGE_BYTES:
        raise CheckRefusal("bad_message", f"send JSON text of at most {MESSAGE_BYTES} bytes")
    try:
        return _messages.validate_json(text)
    except ValidationError as err:
        first = err.errors(include_input=False, include_url=False)[0]
        where = ".".join(str(p) for p in first["loc"]) or "message"
        raise CheckRefusal("bad_message", f"{where[:60]}: {first['msg']}") from None


@dataclass(frozen=True)
class CheckTarget:
    """Whose check this is and what it streams."""

    participant_id: int
    limits: CheckLimits
    env: EnvSpec
    step_wait_ms: int


def find_checking(session: Session, token: str) -> CheckTarget:
    """The participant with ``token`` on the check page, not yet measured; CheckRefusal else."""
    participant = participant_by_token(session, token)
    if participant is None:
        raise CheckRefusal("unknown_token", "no participant has this token")
    record = participant_check(participant)
    page = current_page(participant)
    if page.kind != "check" or record is None or record.state != "due":
        raise CheckRefusal("not_checking", f"the participant is on the {page.kind} page")
    study = session.get(Study, participant.study_id)
    first = min(study.conditions, key=lambda c: c.position)
    return CheckTarget(participant.id, record.limits, condition_env(first), first.step_wait_ms)


def store_outcome(
    session: Session, participant_id: int, figures: CheckFigures, t_measured: float
) -> CheckRecord:
    """Store the figures and the outcome once, and move the participant on or screen them out;
    a check decided already (in another tab) stays as it is and is returned."""
    found = session.get(Participant, participant_id, with_for_update=True)
    record = participant_check(found)
    if record is None or record.state != "due" or current_page(found).kind != "check":
        if record is None:
            raise CheckRefusal("not_checking", "the participant's flow has no check")
        return record
    decided = CheckRecord(record.limits, figures, figures.failed(record.limits), t_measured)
    found.pre_check = decided.to_json()
    if decided.failed:
        screen_out_unfit(found)
    else:
        advance(found)
    return decided


def render_frames(env_name: EnvSpec, n: int, seed: int) -> list[bytes]:
    """``n`` successive frames (PNGs) of a fresh ``env_name`` stepped with random actions."""
    env = make_env(env_name)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    encoder = FrameEncoder()
    frames = []
    try:
        for _ in range(n):
            frames.append(encoder(env))
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    return frames


def frame_message(header: dict[str, Any], png: bytes) -> bytes:
    """A binary frame as ``/ws/live`` sends them: header length, JSON header, PNG."""
    head = json.dumps(header).encode()
    return struct.pack(">I", len(head)) + head + png


class CheckRun:
    """One page's check in progress: the pings out and back, the frames, the paints."""

    def __init__(self, target: CheckTarget, tolerance: float) -> None:
        self.target = target
        self.tolerance = tolerance
        self.sync = ClockSync()
        self.rtts: list[float] = []
        self.pending: dict[int, float] = {}
        self.pings = 0
        self.page_pings = 0
        self.frames: list[SentFrame] = []
        self.paints: dict[int, Paint] = {}
        self.report: Report | None = None
        self.reported_due = False
        """The page has been asked for its report."""
        self.reported = asyncio.Event()

    def ping(self, now: float) -> dict[str, Any]:
        """The next ping, sent at ``now``."""
        ping_id = self.pings
        self.pings += 1
        self.pending[ping_id] = now
        return {"type": "ping", "id": ping_id, "t": now * 1000.0}

    def receive(self, message: Any, received: float) -> dict[str, Any] | None:
        """Take a page's message that arrived at ``received``; the answer to send, if any."""
        if isinstance(message, Pong):
            sent = self.pending.pop(message.id, None)
            if sent is None:
                raise CheckRefusal("bad_message", f"pong: no ping {message.id} is waiting")
            self.rtts.append(received - sent)
            self.sync.add(sent, message.t / 1000.0, received)
            return None
        if isinstance(message, PagePing):
            self.page_pings += 1
            if self.page_pings > PAGE_PINGS:
                raise CheckRefusal("bad_message", f"ping: at most {PAGE_PINGS} pings")
            return {"type": "pong", "id": message.id, "t": received * 1000.0, "echo": message.t}
        if isinstance(message, Shown):
            if message.seq >= len(self.frames) or message.seq in self.paints:
                raise CheckRefusal("bad_message", f"shown: frame {message.seq} was not sent")
            self.paints[message.seq] = Paint(message.t / 1000.0, received)
            return None
        if isinstance(message, Report):
            if self.report is not None or not self.reported_due:
                raise CheckRefusal("bad_message", "report: one, once asked")
            self.report = message
            self.reported.set()
            return None
        raise CheckRefusal("bad_message", "hello: only the first message")

    def figures(self) -> CheckFigures:
        """The figures from what came back."""
        offset = self.sync.offset() if self.sync.synced else None
        report = self.report.model_dump(exclude={"type"}) if self.report is not None else {}
        return figures_of(
            self.rtts,
            self.pings,
            offset,
            self.frames,
            self.paints,
            self.target.step_wait_ms,
            report,
            self.tolerance,
        )


class Sender:
    """One socket's messages, one at a time, each stamped as it leaves: a ping waiting behind a
    frame takes its time when it is actually sent."""

    def __init__(self, websocket: WebSocket) -> None:
        self.websocket = websocket
        self._lock = asyncio.Lock()

    async def send(self, build: Callable[[], dict[str, Any] | bytes]) -> None:
        """Send what ``build`` makes at the moment the socket is free (JSON, or a frame)."""
        async with self._lock:
            data = build()
            if isinstance(data, bytes):
                await self.websocket.send_bytes(data)
            else:
                await self.websocket.send_text(json.dumps(data))

    async def refuse(self, code: str, message: str) -> None:
        """Send an error and close with 1008 (the page may be gone already)."""
        error = {"type": "error", "code": code, "message": message}
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await self.send(lambda: error)
            await self.websocket.close(CLOSE_POLICY, code)


async def _pings(out: Sender, run: CheckRun, now: Callable[[], float]) -> None:
    while True:
        await out.send(lambda: run.ping(now()))
        await asyncio.sleep(PING_INTERVAL_S)


async def _drive(out: Sender, run: CheckRun, db: Any, now: Callable[[], float]) -> None:
    """Ping, stream the frames at their pace, ask for the report, decide, answer, close."""
    target = run.target
    step = target.step_wait_ms / 1000.0
    n = max(1, round(target.limits.seconds / step))
    seed = secrets.randbelow(2**31)
    rendering = asyncio.create_task(asyncio.to_thread(render_frames, target.env, n, seed))
    start = now()
    welcome = {
        "type": "welcome",
        "frames": n,
        "step_wait_ms": target.step_wait_ms,
        "seconds": PING_LEAD_S + n * step,
        "t": start * 1000.0,
    }
    await out.send(lambda: welcome)
    pinging = asyncio.create_task(_pings(out, run, now))
    try:
        frames = await rendering
        first = max(start + PING_LEAD_S, now())
        for seq, png in enumerate(frames):
            due = first + seq * step
            await asyncio.sleep(max(0.0, due - now()))

            def stamped(seq: int = seq, due: float = due, png: bytes = png) -> bytes:
                sent = now()
                run.frames.append(SentFrame(seq, due, sent))
                header = {"seq": seq, "t": sent * 1000.0, "due": due * 1000.0}
                return frame_message(header, png)

            await out.send(stamped)
        await asyncio.sleep(PAINT_GRACE_S)
    finally:
        pinging.cancel()
    run.reported_due = True
    await out.send(lambda: {"type": "report_due"})
    try:
        await asyncio.wait_for(run.reported.wait(), REPORT_WAIT_S)
    except TimeoutError:
        await out.refuse("no_report", f"no report within {REPORT_WAIT_S:g} s")
        return
    record = await db.run(store_outcome, target.participant_id, run.figures(), now())
    figures = None if record.figures is None else asdict(record.figures)
    result = {"type": "result", "passed": record.state == "passed", "failed": list(record.failed)}
    await out.send(lambda: {**result, "figures": figures})
    await out.websocket.close(CLOSE_NORMAL)


def claim_lasts(limits: CheckLimits) -> float:
    """Seconds a check's claim holds: the longest its schedule runs, and a margin."""
    return PING_LEAD_S + limits.seconds + PAINT_GRACE_S + REPORT_WAIT_S + CLAIM_MARGIN_S


async def check_endpoint(websocket: WebSocket) -> None:
    """Serve one check page over its WebSocket until the check ends or the page goes; one check
    of a participant at a time, on whichever process (a second page of theirs is refused
    ``check_running``: ``server.participants.check_claim``)."""
    state = websocket.app.state
    settings, db, clock = state.settings, state.db, state.clock
    out = Sender(websocket)
    holder = secrets.token_hex(8)
    await websocket.accept()
    try:
        text = await asyncio.wait_for(websocket.receive_text(), settings.hello_timeout)
        hello = parse(text)
        if not isinstance(hello, Hello):
            raise CheckRefusal("not_hello", "the first message must be a hello")
        target = await db.run(find_checking, hello.token)
        lasts = claim_lasts(target.limits)
        if not await db.run(claim_check, target.participant_id, holder, clock.now(), lasts):
            raise CheckRefusal("check_running", "another page of the participant is checking")
    except TimeoutError:
        await out.refuse("no_hello", "no hello within the time")
        return
    except CheckRefusal as err:
        await out.refuse(err.code, err.message)
        return
    except (WebSocketDisconnect, RuntimeError, KeyError):
        return
    run = CheckRun(target, settings.ws_time_tolerance)
    driver = asyncio.create_task(_drive(out, run, db, clock.now))
    try:
        while not driver.done():
            message = await websocket.receive()
            received = clock.now()
            if message["type"] == "websocket.disconnect":
                break
            answer = run.receive(parse(message.get("text")), received)
            if answer is not None:
                await out.send(lambda answer=answer: answer)
    except CheckRefusal as err:
        driver.cancel()
        await out.refuse(err.code, err.message)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        if not driver.done():
            driver.cancel()
        with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
            await driver
        with contextlib.suppress(StorageError):  # else the claim lapses by itself
            await db.run(release_check, target.participant_id, holder)
