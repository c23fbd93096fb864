"""A simulated participant page: the browser's side of the live protocol, over a real WebSocket.

It does what the web page does: sends hello, answers clock-sync pings at once, paints each
frame on the next display refresh and reports the paint time, and sends feedback, advice and
vetoes stamped with the time of the key press. A ``Network`` gives it a browser clock that is
off by ``offset`` (and drifts), a one-way ``delay`` with ``jitter`` in both directions (in
order, as TCP delivers), and the display's refresh. A ``Behaviour`` decides what to press on
each painted frame; ``OracleBehaviour`` (server/live/sim_behaviour.py) is the thesis's oracle
at a reaction delay.

The page keeps the ground truth the server cannot see: when each frame was painted and what
was on screen at each key press, on the browser's clock. Tests and benchmarks compare the
server's records against it.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed

from server.live.protocol import decode_frame
from server.live.sim_behaviour import Behaviour, OracleBehaviour, Paint

__all__ = ["Behaviour", "Network", "OracleBehaviour", "Paint", "Press", "SimulatedPage"]


@dataclass(frozen=True)
class Network:
    """The browser's clock and the path to the server as the page experiences them."""

    offset: float = 0.0
    """Browser clock minus server clock, seconds."""
    drift_ppm: float = 0.0
    """How fast the browser's clock gains, parts per million."""
    delay: float = 0.0
    """One-way delay, seconds, each direction."""
    jitter: float = 0.0
    """Extra one-way delay, uniform in [0, jitter] seconds, per message."""
    refresh: float | None = 1 / 60
    """Seconds between display refreshes; frames are painted on them (None: at once)."""


@dataclass
class Press:
    """A key press the page sent, with what was on screen."""

    id: str
    kind: str
    t: float
    """Browser seconds of the press."""
    frame: int | None
    step: int | None
    episode: int | None
    fields: dict[str, Any] = field(default_factory=dict)
    local: float = 0.0
    """True seconds of the press on this machine (the server's clock)."""


class SimulatedPage:
    """One participant page over a real WebSocket, with a simulated clock and network."""

    def __init__(
        self,
        url: str,
        token: str,
        network: Network | None = None,
        behaviour: Behaviour | None = None,
        seed: int = 0,
        on_paint: Callable[[SimulatedPage, Paint], None] | None = None,
    ) -> None:
        self.url = url
        self.token = token
        self.network = network or Network()
        self.behaviour = behaviour
        self.on_paint = on_paint
        self.rng = random.Random(seed)
        self.messages: list[dict[str, Any]] = []
        """Control messages in the order the page received them."""
        self.frames_received = 0
        self.paints: dict[int, Paint] = {}
        self.presses: list[Press] = []
        self.answered: dict[str, float] = {}
        """True seconds at which each event's ack or refusal reached the page, by event id."""
        self.on_screen: Paint | None = None
        self.headers: dict[int, dict[str, Any]] = {}
        """Every frame's header by sequence number (a page keeps the frames for its clips)."""
        self.answerer: Callable[[SimulatedPage, dict[str, Any]], str] | None = None
        """Answers each preference query as it arrives (after ``answer_after`` seconds)."""
        self.answer_after = 1.0
        self.answers: dict[str, dict[str, Any]] = {}
        """Every answer the page sent, by its event id."""
        self.clip_frames: dict[int, list[int]] = {}
        """The frames each query's clips were sent again with (``frames``), by query id."""
        self.queries_shown: dict[int, float] = {}
        """Browser seconds at which each preference query arrived, by its id."""
        self._ids = itertools.count(1)
        self._origin = time.time()
        self._mono = time.monotonic()
        self._ws: ClientConnection | None = None
        self._tasks: list[asyncio.Task[Any]] = []
        self._inbox: asyncio.Queue[tuple[float, str | bytes]] = asyncio.Queue()
        self._outbox: asyncio.Queue[tuple[float, str]] = asyncio.Queue()
        self._last_in = 0.0
        self._last_out = 0.0
        self._unpainted: dict[str, Any] | None = None
        self._paint_at: asyncio.TimerHandle | None = None
        self._changed = asyncio.Event()
        self.closed = asyncio.Event()

    # -- clocks ----------------------------------------------------------------------------------

    def local(self) -> float:
        """True time on this machine (the server's clock up to a millisecond), seconds."""
        return self._origin + (time.monotonic() - self._mono)

    def browser_time(self, local: float | None = None) -> float:
        """The browser's clock at true time ``local`` (default now), seconds."""
        local = self.local() if local is None else local
        return local + self.network.offset + (local - self._origin) * self.network.drift_ppm * 1e-6

    def _local_of(self, browser: float) -> float:
        n = self.network
        return (browser - n.offset + self._origin * n.drift_ppm * 1e-6) / (1 + n.drift_ppm * 1e-6)

    def _one_way(self) -> float:
        return self.network.delay + self.rng.uniform(0.0, self.network.jitter)

    # -- connection ------------------------------------------------------------------------------

    async def open(self, resume: bool = False) -> None:
        """Connect, send hello, and start answering."""
        self._ws = await connect(self.url, max_size=2**22, ping_interval=None)
        self._tasks = [
            asyncio.create_task(self._read()),
            asyncio.create_task(self._deliver()),
            asyncio.create_task(self._transmit()),
        ]
        last = max(self.paints) if self.paints else None
        self.send({"type": "hello", "token": self.token, "resume": resume, "last_seq": last})

    async def close(self) -> None:
        """Go away abruptly, as a reload or a lost network does."""
        if self._paint_at is not None:
            self._paint_at.cancel()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        if self._ws is not None:
            with contextlib.suppress(Exception):
                await self._ws.close()
        self.closed.set()

    async def _read(self) -> None:
        try:
            async for data in self._ws:
                self._last_in = max(self._last_in, self.local() + self._one_way())
                self._inbox.put_nowait((self._last_in, data))
        except ConnectionClosed:
            pass
        finally:
            self._inbox.put_nowait((self.local(), b""))

    async def _deliver(self) -> None:
        while True:
            at, data = await self._inbox.get()
            await _sleep_until(self, at)
            if data == b"":
                self.closed.set()
                self._changed.set()
                return
            if isinstance(data, bytes):
                self._frame(data)
            else:
                self._control(json.loads(data))

    async def _transmit(self) -> None:
        while True:
            at, text = await self._outbox.get()
            await _sleep_until(self, at)
            with contextlib.suppress(ConnectionClosed):
                await self._ws.send(text)

    def send(self, message: dict[str, Any]) -> None:
        """Send a message now; it reaches the server one network delay later."""
        self.send_raw(json.dumps(message))

    def send_raw(self, text: str) -> None:
        """Send any text, well-formed or not."""
        self._last_out = max(self._last_out, self.local() + self._one_way())
        self._outbox.put_nowait((self._last_out, text))

    # -- what arrives ----------------------------------------------------------------------------

    def _control(self, message: dict[str, Any]) -> None:
        if message.get("type") == "ping":
            self.send({"type": "pong", "id": message["id"], "t": self.browser_time() * 1000.0})
            return
        if message.get("type") == "query":
            self.queries_shown[message["id"]] = self.browser_time()
            if self.answerer is not None:
                answer = self.answerer(self, message)
                loop = asyncio.get_running_loop()
                loop.call_later(self.answer_after, lambda: self.answer(message["id"], answer))
        self.messages.append(message)
        ref = message.get("id") if message.get("type") == "ack" else message.get("ref")
        if isinstance(ref, str):
            self.answered.setdefault(ref, self.local())
        self._changed.set()

    def _frame(self, data: bytes) -> None:
        header, _png = decode_frame(data)
        if header.get("type") == "clip_frame":  # a clip's frame sent again: kept, not painted
            self.clip_frames.setdefault(int(header["query"]), []).append(int(header["seq"]))
            self._changed.set()
            return
        self.frames_received += 1
        self.headers[int(header["seq"])] = header
        self._unpainted = header  # a newer frame replaces one not painted yet
        if self._paint_at is None:
            refresh = self.network.refresh
            now = self.browser_time()
            paint = now if not refresh else math.ceil(now / refresh) * refresh
            loop = asyncio.get_running_loop()
            self._paint_at = loop.call_later(
                max(0.0, self._local_of(paint) - self.local()), self._paint, paint
            )

    def _paint(self, t: float) -> None:
        self._paint_at = None
        header, self._unpainted = self._unpainted, None
        if header is None:
            return
        paint = Paint(int(header["seq"]), header, t)
        self.paints[paint.seq] = paint
        self.on_screen = paint
        self.send({"type": "shown", "seq": paint.seq, "t": t * 1000.0})
        self._changed.set()
        if self.on_paint is not None:
            self.on_paint(self, paint)
        if self.behaviour is not None:
            loop = asyncio.get_running_loop()
            for after, fields in self.behaviour.react(self, paint):
                if after <= 0:
                    self.press(**fields)
                else:
                    loop.call_later(after, lambda f=fields: self.press(**f))

    # -- what the participant does ---------------------------------------------------------------

    def visibility(self, hidden: bool) -> None:
        """The page is hidden (another tab) or shown again: say so, as the training page does in
        a study with ``pause_when_hidden``."""
        self.send({"type": "visibility", "hidden": hidden, "t": self.browser_time() * 1000.0})

    def press(self, type: str, **fields: Any) -> Press:  # noqa: A002 - the protocol's name
        """Press a key now: send the event with the browser time and the frame on screen."""
        local = self.local()
        t = self.browser_time(local)
        shown = self.on_screen
        event_id = f"e{next(self._ids)}-{self.rng.getrandbits(32):08x}"
        message = {"type": type, "id": event_id, "t": t * 1000.0, **fields}
        if shown is not None:
            message["frame"] = shown.seq
        press = Press(
            event_id,
            type,
            t,
            shown.seq if shown else None,
            shown.step if shown else None,
            int(shown.header["episode"]) if shown else None,
            fields,
            local,
        )
        self.presses.append(press)
        self.send(message)
        return press

    def answer(self, query: int, answer: str) -> str:
        """Answer preference query ``query`` now; returns the event's id."""
        t = self.browser_time()
        event_id = f"e{next(self._ids)}-{self.rng.getrandbits(32):08x}"
        shown = self.queries_shown.get(query, t)
        message = {"type": "answer", "id": event_id, "query": query, "answer": answer}
        self.answers[event_id] = message
        self.send({**message, "t": t * 1000.0, "shown": shown * 1000.0})
        return event_id

    async def wait_for(
        self, predicate: Callable[[dict[str, Any]], bool], timeout: float = 30.0, start: int = 0
    ) -> dict[str, Any]:
        """The first control message from index ``start`` on that satisfies ``predicate``."""
        deadline = self.local() + timeout
        seen = start
        while True:
            for message in self.messages[seen:]:
                if predicate(message):
                    return message
            seen = len(self.messages)
            left = deadline - self.local()
            if left <= 0 or self.closed.is_set():
                raise TimeoutError(
                    f"no matching message within {timeout} s; last: {self.messages[-3:]}"
                )
            self._changed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), left)

    async def wait_type(self, kind: str, timeout: float = 30.0, start: int = 0) -> dict[str, Any]:
        """The first control message of type ``kind`` from index ``start`` on."""
        return await self.wait_for(lambda m: m.get("type") == kind, timeout, start)

    async def wait_paint(self, predicate: Callable[[Paint], bool], timeout: float = 30.0) -> Paint:
        """The first painted frame that satisfies ``predicate`` (painted before or after now)."""
        deadline = self.local() + timeout
        while True:
            for paint in self.paints.values():
                if predicate(paint):
                    return paint
            left = deadline - self.local()
            if left <= 0 or self.closed.is_set():
                raise TimeoutError(f"no matching frame within {timeout} s")
            self._changed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), left)


async def _sleep_until(page: SimulatedPage, local: float) -> None:
    delay = local - page.local()
    if delay > 0:
        await asyncio.sleep(delay)
