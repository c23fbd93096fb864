"""One participant page's WebSocket: ordered sends, clock-sync pings, the page's rates.

A page is held to human rates: its events (key presses and clicks) pass a token bucket of
``ws_event_rate`` per second with bursts of ``ws_event_burst``, and every message the server
refuses fills a second bucket, ``ws_abuse_limit`` deep and draining at the same rate; a page
that overflows it is closed with 1008. Neither bucket is ever reached by a person. Messages a
page produces by itself are held to what it can produce: a pong answers a ping the server sent,
and a page reports at most the frames it was sent (``SHOWN_SLACK`` more, for a page that comes
back); past that each is refused.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel
from starlette.websockets import WebSocket, WebSocketDisconnect, WebSocketState

from agents.refusal import Refusal
from server.live.clock import ClockSync, ServerClock
from server.live.protocol import (
    CLOSE_NORMAL,
    CLOSE_POLICY,
    ErrorMessage,
    EventMessage,
    Ping,
    Pong,
    Shown,
)

if TYPE_CHECKING:
    from server.settings import Settings

log = logging.getLogger(__name__)

SHOWN_SLACK = 8
"""Paint reports a page may send beyond the frames this connection sent it (frames of the
connection before, reported after a reconnect)."""
ABUSE = "too many refused messages"
"""The close reason of a page that piled up refusals faster than they drain."""
FLUSH_WAIT = 5.0
"""Seconds a closing socket waits for the answers still going out (refusals, and acks of events
being committed), so that every message the server read is answered before the close."""


class RateLimit:
    """A token bucket: ``burst`` tokens at first, refilled at ``rate`` per second up to ``burst``.

    Each ``take`` spends a token if there is one. Times are the caller's (server seconds).
    """

    def __init__(self, rate: float, burst: int, now: float) -> None:
        self.rate = rate
        self.burst = burst
        self._tokens = float(burst)
        self._at = now

    def tokens(self, now: float) -> float:
        """Tokens in the bucket at ``now``."""
        return min(self.burst, self._tokens + self.rate * max(0.0, now - self._at))

    def take(self, now: float) -> bool:
        """Spend a token at ``now``; False (nothing spent) if the bucket is empty."""
        self._tokens, self._at = self.tokens(now), max(self._at, now)
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True


class Connection:
    """A page's socket: sends in order, pings for clock sync, maps the browser's clock, and
    holds the page to its event rate."""

    def __init__(self, websocket: WebSocket, clock: ServerClock, settings: Settings) -> None:
        self.websocket = websocket
        self.clock = clock
        self.ping_interval = settings.ping_interval
        self.burst = settings.ping_burst
        self.sync = ClockSync()
        self.open = True
        self.reading = True
        """False once the page is to be closed: the endpoint reads no more of it."""
        now = clock.now()
        self.events = RateLimit(settings.ws_event_rate, settings.ws_event_burst, now)
        """What the page's events pass (``ws_event_rate``, ``ws_event_burst``)."""
        self.refusals = RateLimit(settings.ws_event_rate, settings.ws_abuse_limit, now)
        """What every refusal spends; when it is empty the page is closed (``ws_abuse_limit``)."""
        self.rate_limited = 0
        """Events refused by the rate limit on this connection."""
        self.refused = 0
        """Messages of the page refused on this connection, the rate-limited ones among them."""
        self.frames_sent = 0
        self.shown_reports = 0
        self.close_code = CLOSE_NORMAL
        self.close_reason = ""
        self._lock = asyncio.Lock()
        self._ids = itertools.count(1)
        self._pings: dict[int, float] = {}
        self._synced = asyncio.Event()
        self._pinging: asyncio.Task[None] | None = None
        self._posted: set[asyncio.Task[bool]] = set()

    async def send(self, message: BaseModel) -> bool:
        """Send a control message; False if the page is gone."""
        return await self._send(message.model_dump_json())

    async def send_bytes(self, data: bytes) -> bool:
        """Send a binary frame message; False if the page is gone."""
        self.frames_sent += 1
        return await self._send(data)

    async def _send(self, data: str | bytes) -> bool:
        if not self.open:
            return False
        async with self._lock:
            try:
                if isinstance(data, bytes):
                    await self.websocket.send_bytes(data)
                else:
                    await self.websocket.send_text(data)
                return True
            except (WebSocketDisconnect, RuntimeError, OSError) as err:
                log.info("a page's socket failed: %s", err)
                self.open = False
                return False

    def post(self, message: BaseModel) -> None:
        """Send a control message without waiting (from a synchronous handler)."""
        task = asyncio.create_task(self.send(message))
        self._posted.add(task)
        task.add_done_callback(self._posted.discard)
        task.add_done_callback(_drop_result)

    def refuse(self, error: ErrorMessage, now: float) -> None:
        """Refuse a message of the page at ``now``: send ``error`` without waiting; when the
        page's refusals overflow ``ws_abuse_limit``, read no more of it and close with 1008."""
        self.refused += 1
        if error.code == "rate_limited":
            self.rate_limited += 1
        self.post(error)
        if not self.refusals.take(now) and self.reading:
            self.shut(CLOSE_POLICY, ABUSE)

    def admit(self, message: object, now: float) -> bool:
        """True if ``message`` may go on to the session. Refused here: an event over the rate
        limit (``rate_limited``, counted in ``rate_limited``), a pong that answers no ping, and
        paint reports beyond the frames the page was sent."""
        if isinstance(message, Pong) and message.id not in self._pings:
            text = f"pong {message.id} answers no ping"
            self.refuse(ErrorMessage(code=Refusal.BAD_MESSAGE, message=text), now)
            return False
        if isinstance(message, Shown):
            self.shown_reports += 1
            if self.shown_reports > self.frames_sent + SHOWN_SLACK:
                text = f"more paint reports than the {self.frames_sent} frames sent"
                self.refuse(ErrorMessage(code=Refusal.BAD_MESSAGE, message=text), now)
                return False
        if not isinstance(message, EventMessage) or self.events.take(now):
            return True
        limit = f"{self.events.rate:g} a second (bursts of {self.events.burst})"
        self.refuse(
            ErrorMessage(
                code=Refusal.RATE_LIMITED,
                ref=getattr(message, "id", None),
                message=f"more events than a person makes, {limit}: this one was not taken",
            ),
            now,
        )
        return False

    def shut(self, code: int, reason: str) -> None:
        """Read no more of the page: the endpoint answers what it read, then closes the socket
        with ``code`` and ``reason``."""
        self.reading = False
        self.close_code, self.close_reason = code, reason

    # -- clock sync ------------------------------------------------------------------------------

    def start_pings(self) -> None:
        """Start the clock-sync pings: a burst now, then one every ``ping_interval``."""
        self._pinging = asyncio.create_task(self._ping_loop(), name="clock-sync")

    async def _ping_loop(self) -> None:
        for _ in range(self.burst):
            await self.ping()
            await asyncio.sleep(0.02)
        while self.open:
            await asyncio.sleep(self.ping_interval)
            await self.ping()

    async def ping(self) -> None:
        """Send one clock-sync ping."""
        ping_id = next(self._ids)
        if len(self._pings) > 64:  # unanswered pings are forgotten, not kept forever
            for old in sorted(self._pings)[:32]:
                del self._pings[old]
        t = self.clock.now()
        self._pings[ping_id] = t
        await self.send(Ping(id=ping_id, t=t * 1000.0))

    def pong(self, message: Pong, received: float) -> None:
        """A pong arrived at ``received``: one more clock-sync sample."""
        sent = self._pings.pop(message.id, None)
        if sent is None:
            return
        self.sync.add(sent, message.t / 1000.0, received)
        if self.sync.samples >= self.burst:
            self._synced.set()

    async def wait_synced(self, timeout: float = 3.0) -> bool:
        """Wait for the first burst of pongs (at most ``timeout``); True if synced."""
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._synced.wait(), timeout)
        return self.sync.synced

    def to_server(self, t_browser: float, fallback: float) -> tuple[float, float | None]:
        """A browser time (seconds) on the server's clock, and the offset used.

        Before the first round trip there is no offset to use: ``fallback`` (the receive
        time) stands in, and the offset is None.
        """
        if not self.sync.synced:
            return fallback, None
        try:
            t, offset = self.sync.to_server(t_browser), self.sync.offset()
        except ArithmeticError:  # a page whose pongs fit no clock (a frozen one: rate -1)
            return fallback, None
        if not (math.isfinite(t) and math.isfinite(offset)):
            return fallback, None
        return t, offset

    async def close(self, code: int | None = None, reason: str | None = None) -> None:
        """Send the refusals still queued, stop pinging and close the socket (with ``code``, else
        as ``shut`` asked, else normally)."""
        if code is not None:
            self.shut(code, reason or "")
        await settle(self._posted)
        self.open = False
        if self._pinging is not None:
            self._pinging.cancel()
        if self.websocket.application_state == WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await self.websocket.close(self.close_code, self.close_reason)
        if self.refused:
            log.info(
                "a page closed (%d %s) after %d refused messages, %d over the event rate",
                self.close_code,
                self.close_reason or "-",
                self.refused,
                self.rate_limited,
            )


async def settle(tasks: set[asyncio.Task[Any]], timeout: float = FLUSH_WAIT) -> None:
    """Wait for ``tasks`` (at most ``timeout``; a page that does not read holds sends up)."""
    if tasks:
        await asyncio.wait(set(tasks), timeout=timeout)


def _drop_result(task: asyncio.Task[object]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.warning("sending to a page failed: %s", task.exception())
