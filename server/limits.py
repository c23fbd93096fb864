"""Limits on what one connection may cost the server: headers, bodies, slow clients, descriptors.

uvicorn faces the network directly on a lab machine (docs/deploy.md, section 1), so the server
bounds every request itself rather than relying on a proxy:

- **Headers**: uvicorn's h11 implementation, whose parser refuses a request line and headers
  over ``max_header_bytes`` (400, connection closed). httptools, which uvicorn picks when it is
  installed, buffers headers of any size, so the server asks for h11 by name.
- **Slow headers**: ``GuardedH11Protocol`` gives each request head ``header_timeout_s`` seconds
  from when the connection opens or its previous response ends; a client that sends one byte a
  second (slowloris) or nothing at all is answered 408 and closed. uvicorn's own keep-alive
  timeout starts again with every byte received, and there is none before the first request.
- **Bodies**: ``BodyLimit`` refuses a declared ``Content-Length`` over ``max_body_bytes`` with 413
  before the app runs, counts the bytes of a streamed body and refuses it as soon as they pass
  the limit, and gives a body ``body_timeout_s`` seconds to arrive (408): no route ever reads
  more, so a participant's form that is too large creates and stores nothing.
- **Connections**: uvicorn's ``limit_concurrency`` answers 503 beyond ``max_connections`` open
  connections and WebSockets, and the process's descriptor limit is raised to its hard limit
  at start (``raise_descriptor_limit``), so the cap is reached before the descriptors run out.
"""

from __future__ import annotations

import asyncio
import json
import resource
import time
from typing import Any

import h11
from starlette.types import ASGIApp, Message, Receive, Scope, Send
from uvicorn.protocols.http.h11_impl import H11Protocol

from server.settings import Settings

DESCRIPTOR_RESERVE = 128
"""Descriptors kept back from ``max_connections`` for the database, the worker processes'
pipes, logs and the listening socket."""
REQUEST_TIMEOUT = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain; charset=utf-8\r\n"
    b"connection: close\r\ncontent-length: 16\r\n\r\nrequest too slow"
)


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline for every request's line and headers."""

    header_timeout = 10.0
    """Seconds a request head may take (set by ``guarded_protocol``)."""
    _head_deadline: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._await_head()

    def connection_lost(self, exc: Exception | None) -> None:
        self._head_arrived()
        super().connection_lost(exc)

    def handle_events(self) -> None:
        super().handle_events()
        if self.conn.their_state is not h11.IDLE:  # a whole request head has been parsed
            self._head_arrived()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing() and self.conn.their_state is h11.IDLE:
            self._await_head()  # the next request of a keep-alive connection, if any

    def _await_head(self) -> None:
        self._head_arrived()
        self._head_deadline = self.loop.call_later(self.header_timeout, self._head_too_slow)

    def _head_arrived(self) -> None:
        if self._head_deadline is not None:
            self._head_deadline.cancel()
            self._head_deadline = None

    def _head_too_slow(self) -> None:
        self._head_deadline = None
        if not self.transport.is_closing() and self.conn.their_state is h11.IDLE:
            self.transport.write(REQUEST_TIMEOUT)
            self.transport.close()


def guarded_protocol(header_timeout: float) -> type[GuardedH11Protocol]:
    """The protocol class uvicorn is given, with its head deadline."""
    return type("GuardedH11Protocol", (GuardedH11Protocol,), {"header_timeout": header_timeout})


def raise_descriptor_limit() -> int:
    """Raise the soft limit on open descriptors to the hard limit; the soft limit now."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    target = hard if hard != resource.RLIM_INFINITY else max(soft, 1 << 20)
    if soft == resource.RLIM_INFINITY or soft >= target:
        return soft
    try:
        resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
    except (ValueError, OSError):
        return soft
    return target


def connection_cap(settings: Settings, descriptors: int) -> int:
    """``max_connections``, or fewer when the descriptors would run out first."""
    return max(1, min(settings.max_connections, descriptors - DESCRIPTOR_RESERVE))


def connection_options(settings: Settings, descriptors: int | None = None) -> dict[str, Any]:
    """uvicorn's settings for the limits above (``descriptors``: the soft limit; default now)."""
    if descriptors is None:
        descriptors = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    return {
        "http": guarded_protocol(settings.header_timeout_s),
        "h11_max_incomplete_event_size": settings.max_header_bytes,
        "timeout_keep_alive": settings.keep_alive_s,
        "limit_concurrency": connection_cap(settings, descriptors),
    }


class BodyLimit:
    """ASGI middleware: no HTTP request body over ``max_bytes`` or slower than ``timeout_s``
    reaches a route; the client is answered 413 (408) and the route sees a disconnect."""

    def __init__(self, app: ASGIApp, max_bytes: int, timeout_s: float) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.timeout_s = timeout_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = declared_length(scope)
        if declared is not None and declared > self.max_bytes:
            await refuse(scope, send, 413, self.max_bytes)
            return
        deadline = time.monotonic() + self.timeout_s
        received = 0
        body_done = False
        refused = False
        started = False

        async def limited_receive() -> Message:
            nonlocal received, body_done, refused
            if refused:
                return {"type": "http.disconnect"}
            if body_done:
                return await receive()  # waiting for a disconnect: no deadline
            try:
                message = await asyncio.wait_for(receive(), deadline - time.monotonic())
            except TimeoutError:
                refused = True
                if not started:
                    await refuse(scope, send, 408, self.max_bytes)
                return {"type": "http.disconnect"}
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                body_done = not message.get("more_body", False)
                if received > self.max_bytes:
                    refused = True
                    if not started:
                        await refuse(scope, send, 413, self.max_bytes)
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if refused:
                return  # the refusal has been sent; the route's answer goes nowhere
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not refused:
                raise  # a route that fails on the disconnect it was given is no error


def declared_length(scope: Scope) -> int | None:
    """The request's ``Content-Length`` (None: not given, or not a number)."""
    for name, value in scope.get("headers", []):
        if name == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None


async def refuse(scope: Scope, send: Send, status: int, max_bytes: int) -> None:
    """Answer ``status`` (413 too large, 408 too slow) and close the connection: a page of the
    study link gets the message in its language, anything else JSON."""
    path = scope.get("path", "")
    if path.startswith("/s/"):
        from server.participants.pages import request_refused_page

        accept = next((v for k, v in scope["headers"] if k == b"accept-language"), b"")
        body = request_refused_page(status, max_bytes, accept.decode("latin-1")).encode()
        kind = b"text/html; charset=utf-8"
    else:
        code = "body_too_large" if status == 413 else "body_too_slow"
        message = (
            f"the request body is larger than {max_bytes} bytes"
            if status == 413
            else "the request body took too long to arrive"
        )
        body = json.dumps({"detail": {"code": code, "message": message}}).encode()
        kind = b"application/json"
    headers = [
        (b"content-type", kind),
        (b"content-length", str(len(body)).encode()),
        (b"connection", b"close"),
        (b"cache-control", b"no-store"),
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
