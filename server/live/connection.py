"""One participant page's WebSocket: the hello, ordered sends, clock-sync pings, dispatch.

The endpoint accepts the socket, waits for the hello, finds the participant and attaches the
page to their live session (a new one, or the one still in memory after a reload). Then it
reads messages until the page goes away, stamping each with the server's clock the moment it
arrives (a pong's arrival time is half of the clock-sync measurement).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
from typing import TYPE_CHECKING

from pydantic import BaseModel
from starlette.websockets import WebSocket, WebSocketDisconnect, WebSocketState

from server.live.clock import ClockSync, ServerClock
from server.live.protocol import (
    ErrorMessage,
    Hello,
    Ping,
    Pong,
    ProtocolError,
    parse_browser_message,
)
from server.live.store import LiveRefusal, find_live_participant

if TYPE_CHECKING:
    from server.live.hub import LiveHub

log = logging.getLogger(__name__)

CLOSE_NORMAL = 1000
CLOSE_POLICY = 1008
"""WebSocket close code for a page that broke the protocol or may not train now."""
CLOSE_REPLACED = 4001
"""Another page of the same participant took over."""


class Connection:
    """A page's socket: sends in order, pings for clock sync, maps the browser's clock."""

    def __init__(
        self, websocket: WebSocket, clock: ServerClock, ping_interval: float = 1.0, burst: int = 8
    ) -> None:
        self.websocket = websocket
        self.clock = clock
        self.ping_interval = ping_interval
        self.burst = burst
        self.sync = ClockSync()
        self.open = True
        self._lock = asyncio.Lock()
        self._ids = itertools.count(1)
        self._pings: dict[int, float] = {}
        self._synced = asyncio.Event()
        self._pinging: asyncio.Task[None] | None = None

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
        task.add_done_callback(_drop_result)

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
        return self.sync.to_server(t_browser), self.sync.offset()

    async def close(self, code: int = CLOSE_NORMAL, reason: str = "") -> None:
        """Stop pinging and close the socket."""
        self.open = False
        if self._pinging is not None:
            self._pinging.cancel()
        if self.websocket.application_state == WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await self.websocket.close(code, reason)


def _drop_result(task: asyncio.Task[object]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.warning("sending to a page failed: %s", task.exception())


async def live_endpoint(websocket: WebSocket, hub: LiveHub) -> None:
    """Serve one participant page over its WebSocket until it goes away."""
    await websocket.accept()
    settings = hub.settings
    conn = Connection(websocket, hub.clock, settings.ping_interval, settings.ping_burst)
    session = None
    try:
        try:
            text = await asyncio.wait_for(websocket.receive_text(), settings.hello_timeout)
            hello = parse_browser_message(text)
            if not isinstance(hello, Hello):
                raise ProtocolError("not_hello", "the first message must be a hello")
            participant = await hub.db.run(find_live_participant, hello.token)
        except TimeoutError:
            await conn.send(ErrorMessage(code="no_hello", message="no hello within the time"))
            await conn.close(CLOSE_POLICY, "no hello")
            return
        except (ProtocolError, LiveRefusal) as err:
            await conn.send(ErrorMessage(code=err.code, message=err.message))
            await conn.close(CLOSE_POLICY, err.code)
            return
        session = await hub.attach(participant, conn, hello)
        conn.start_pings()
        while True:
            message = await websocket.receive()
            received = hub.clock.now()
            if message["type"] == "websocket.disconnect":
                break
            text = message.get("text")
            if text is None:
                conn.post(ErrorMessage(code="bad_message", message="send JSON text, not binary"))
                continue
            try:
                parsed = parse_browser_message(text)
            except ProtocolError as err:
                conn.post(ErrorMessage(code=err.code, message=err.message))
                continue
            session.receive(parsed, received, conn)
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        await conn.close()
        if session is not None:
            hub.detach(session, conn)
