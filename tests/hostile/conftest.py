"""Helpers for the hostile-input tests: a raw page that sends anything, a well-behaved page that
trains alongside in its own thread, and the answer the server gave to each message."""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from server.live.protocol import decode_frame
from server.live.sim_client import SimulatedPage

ANSWER_WAIT = 60.0
"""Seconds a raw page waits for the server's answer to one message (a loaded machine is slow;
no test asserts how long an answer took)."""


@dataclass
class Answer:
    """What the server did with a message: the answer waited for, or a close."""

    message: dict[str, Any] | None = None
    close_code: int | None = None
    close_reason: str | None = None
    seen: list[dict[str, Any]] = field(default_factory=list)
    """The other messages that arrived meanwhile."""

    @property
    def error(self) -> dict[str, Any] | None:
        """The answer if it is an ``error``."""
        return self.message if self.message and self.message["type"] == "error" else None


class RawPage:
    """A page that sends whatever it is given, over a blocking WebSocket client.

    It answers pings with its clock (so the session starts its episodes at once), keeps the
    latest frame's header and waits, after each message it sends, for the server's answer.
    """

    def __init__(self, url: str, token: str) -> None:
        self.url = url
        self.token = token
        self.ws: ClientConnection | None = None
        self.last_frame: dict[str, Any] | None = None
        """The header of the latest frame received."""
        self.headers: list[dict[str, Any]] = []
        """The header of every frame received, in order."""
        self._sockets = contextlib.ExitStack()

    def connect(self) -> None:
        """Open the socket, saying nothing yet."""
        self.close()
        self.ws = self._sockets.enter_context(
            connect(self.url, max_size=2**22, open_timeout=ANSWER_WAIT)
        )

    def open(self) -> dict[str, Any]:
        """Connect and say hello; the welcome."""
        self.connect()
        answer = self.send(
            json.dumps({"type": "hello", "token": self.token}),
            lambda m: m["type"] in ("welcome", "error"),
        )
        assert answer.message is not None and answer.message["type"] == "welcome", answer
        return answer.message

    def close(self) -> None:
        """Go away."""
        self._sockets.close()
        self.ws = None

    def ensure_open(self) -> None:
        """Connect again if the server closed the socket (the session resumes)."""
        if self.ws is None:
            self.open()

    def send(
        self, data: str | bytes, done: Callable[[dict[str, Any]], bool] | None = None
    ) -> Answer:
        """Send ``data`` (on a new connection if the last one was closed); then wait until a
        message satisfies ``done`` (default: an ``error``) or the socket closes."""
        self.ensure_open()
        try:
            self.ws.send(data)
        except ConnectionClosed as closed:  # the server closed while the message went out
            return self._closed(Answer(), closed)
        return self.wait(done or (lambda m: m["type"] == "error"))

    def send_all(self, messages: list[dict[str, Any]]) -> None:
        """Send ``messages`` back to back without waiting; stop quietly if the server closes
        the socket on the way (what it already sent is read next, then the close)."""
        self.ensure_open()
        for message in messages:
            try:
                self.ws.send(json.dumps(message))
            except ConnectionClosed:
                return

    def post(self, message: dict[str, Any]) -> None:
        """Send ``message`` without waiting for anything (a reset, a finish)."""
        self.ensure_open()
        self.ws.send(json.dumps(message))

    def event(self, kind: str, **fields: Any) -> Answer:
        """Press a key: send an event on the frame on screen; wait for its ack or refusal."""
        if self.last_frame is None:
            self.wait(lambda m: m["type"] == "frame")
        event_id = fields.setdefault("id", f"raw-{time.monotonic_ns()}")
        message = {"type": kind, "t": time.time() * 1000.0, "frame": self.last_frame["seq"]}
        return self.send(
            json.dumps({**message, **fields}),
            lambda m: m["type"] in ("ack", "error") and event_id in (m.get("id"), m.get("ref")),
        )

    def wait(self, done: Callable[[dict[str, Any]], bool]) -> Answer:
        """Read until a control message (or a frame, as ``{"type": "frame", **header}``)
        satisfies ``done``, or the socket closes; the rest is kept in ``seen``."""
        answer = Answer()
        deadline = time.monotonic() + ANSWER_WAIT
        while True:
            left = deadline - time.monotonic()
            assert left > 0, f"no answer within {ANSWER_WAIT} s; seen {answer.seen[-3:]}"
            try:
                data = self.ws.recv(timeout=left)
            except TimeoutError:
                continue
            except ConnectionClosed as closed:
                return self._closed(answer, closed)
            if isinstance(data, bytes):
                self.last_frame = decode_frame(data)[0]
                self.headers.append(self.last_frame)
                message = {**self.last_frame, "type": "frame"}
            else:
                message = json.loads(data)
            if message.get("type") == "ping":
                pong = {"type": "pong", "id": message["id"], "t": time.time() * 1000.0}
                with contextlib.suppress(ConnectionClosed):  # the close is read next
                    self.ws.send(json.dumps(pong))
                continue
            if done(message):
                answer.message = message
                return answer
            answer.seen.append(message)

    def _closed(self, answer: Answer, closed: ConnectionClosed) -> Answer:
        self.ws = None
        answer.close_code = closed.rcvd.code if closed.rcvd else None
        answer.close_reason = closed.rcvd.reason if closed.rcvd else None
        return answer


class BackgroundPage:
    """A well-behaved participant page, training on its own event loop in a thread while the
    test thread attacks the server."""

    def __init__(self, url: str, token: str, **page: Any) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

        async def make() -> SimulatedPage:
            return SimulatedPage(url, token, **page)

        self.page: SimulatedPage = self.run(make())

    def run(self, coroutine: Coroutine[Any, Any, Any], timeout: float = 120.0) -> Any:
        """Run ``coroutine`` on the page's loop; its result."""
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(timeout)

    def stop(self) -> None:
        """Close the page and its loop."""
        self.run(self.page.close())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(30)
