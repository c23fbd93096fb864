"""One participant page's WebSocket: the hello, ordered sends, clock-sync pings, dispatch.

The endpoint accepts the socket, waits for the hello, finds the participant and attaches the
page to their live session (a new one, or the one still in memory after a reload). Then it
reads messages until the page goes away, stamping each with the server's clock the moment it
arrives (a pong's arrival time is half of the clock-sync measurement).

A page is held to human rates: its events (key presses and clicks) pass a token bucket of
``ws_event_rate`` per second with bursts of ``ws_event_burst``, and every message the server
refuses fills a second bucket, ``ws_abuse_limit`` deep and draining at the same rate; a page
that overflows it is closed with 1008. Neither bucket is ever reached by a person.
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

from server.live.clock import ClockSync, ServerClock
from server.live.protocol import (
    ErrorMessage,
    EventMessage,
    Hello,
    Ping,
    Pong,
    ProtocolError,
    parse_browser_message,
)
from server.live.store import LiveRefusal, find_live_participant

if TYPE_CHECKING:
    from server.live.hub import LiveHub
    from server.settings import Settings

log = logging.getLogger(__name__)

CLOSE_NORMAL = 1000
CLOSE_POLICY = 1008
CLOSE_TOO_BIG = 1009
"""WebSocket close code for a page that broke the protocol or may not train now."""
CLOSE_REPLACED = 4001
"""Another page of the same participant took over."""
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
        """True if ``message`` may go on to the session: anything but an event over the rate
        limit, which is refused here (``rate_limited``, counted in ``rate_limited``)."""
        if not isinstance(message, EventMessage) or self.events.take(now):
            return True
        limit = f"{self.events.rate:g} a second (bursts of {self.events.burst})"
        self.refuse(
            ErrorMessage(
                code="rate_limited",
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


class TooBig(Exception):
    """A message larger than ``ws_max_size``; the socket closes with 1009 and this reason."""


def _check_size(message: dict[str, Any], limit: int) -> None:
    """``TooBig`` if the received ``message`` holds more than ``limit`` bytes.

    The server checks the limit itself, on whole messages, and closes with a closing handshake:
    the WebSocket layer's own limit (16 times this, ``Settings.websocket_options``) cuts the
    connection while the message still streams in, and a sender still writing may then never
    read why.
    """
    text, data = message.get("text"), message.get("bytes")
    if text is not None:
        size = len(text) if len(text) * 4 <= limit else len(text.encode())
    else:
        size = len(data or b"")
    if size > limit:
        raise TooBig(f"a message of {size} bytes exceeds the limit of {limit} bytes")


async def _first_text(websocket: WebSocket, limit: int) -> str:
    """The page's first message, which must be JSON text (the hello)."""
    message = await websocket.receive()
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", CLOSE_NORMAL))
    _check_size(message, limit)
    text = message.get("text")
    if text is None:
        raise ProtocolError("not_hello", "the first message must be a hello, as JSON text")
    return text


async def live_endpoint(websocket: WebSocket, hub: LiveHub) -> None:
    """Serve one participant page over its WebSocket until it goes away."""
    await websocket.accept()
    settings = hub.settings
    conn = Connection(websocket, hub.clock, settings)
    session = None
    try:
        try:
            text = await asyncio.wait_for(
                _first_text(websocket, settings.ws_max_size), settings.hello_timeout
            )
            hello = parse_browser_message(text)
            if not isinstance(hello, Hello):
                raise ProtocolError("not_hello", "the first message must be a hello")
            participant = await hub.db.run(find_live_participant, hello.token)
        except TimeoutError:
            await conn.send(ErrorMessage(code="no_hello", message="no hello within the time"))
            await conn.close(CLOSE_POLICY, "no_hello")
            return
        except (ProtocolError, LiveRefusal) as err:
            await conn.send(ErrorMessage(code=err.code, message=err.message))
            await conn.close(CLOSE_POLICY, err.code)
            return
        session = await hub.attach(participant, conn, hello)
        conn.start_pings()
        while conn.open and conn.reading:
            message = await websocket.receive()
            received = hub.clock.now()
            if message["type"] == "websocket.disconnect":
                break
            _check_size(message, settings.ws_max_size)
            text = message.get("text")
            if text is None:
                refusal = ErrorMessage(code="bad_message", message="send JSON text, not binary")
                conn.refuse(refusal, received)
                continue
            try:
                parsed = parse_browser_message(text)
            except ProtocolError as err:
                conn.refuse(ErrorMessage(code=err.code, message=err.message), received)
                continue
            if conn.admit(parsed, received):
                session.receive(parsed, received, conn)
            else:
                session.rate_limited()
    except TooBig as err:
        conn.shut(CLOSE_TOO_BIG, str(err))
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        if session is not None and conn.open:
            # The events already taken are committed and acknowledged before the close.
            await settle(session.events_in_flight)
        await conn.close()
        if session is not None:
            hub.detach(session, conn)
