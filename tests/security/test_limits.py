"""Against uvicorn on loopback: header and body sizes, slow clients, the connection cap.

Every test talks to 127.0.0.1 only, with a handful of sockets and a few seconds at most.
"""

from __future__ import annotations

import contextlib
import html
import resource
import socket
import time
from collections.abc import Iterator

import pytest
from sqlalchemy import func, select

from server.db.models import Participant
from server.i18n import t
from server.limits import raise_descriptor_limit
from tests.security.conftest import raw_request
from tests.server.conftest import LiveServer, add_study, fast_condition, start_server

HEADER_TIMEOUT = 2.0
MAX_BODY = 64 * 1024
MAX_CONNECTIONS = 12
SLUG = "bounded"


@pytest.fixture(scope="module")
def bounded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A server with small limits, so that the tests stay short."""
    running = start_server(
        tmp_path_factory.mktemp("limits") / "coachable.db",
        header_timeout_s=HEADER_TIMEOUT,
        body_timeout_s=HEADER_TIMEOUT,
        max_body_bytes=MAX_BODY,
        max_connections=MAX_CONNECTIONS,
        workers=1,
    )
    add_study(running.db, SLUG, fast_condition())
    yield running
    running.stop()


def participants(server: LiveServer) -> int:
    return server.db.call(lambda s: s.scalar(select(func.count(Participant.id))))


def connect(server: LiveServer) -> socket.socket:
    return socket.create_connection(("127.0.0.1", server.port), timeout=10)


def answer(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection (or 10 s pass)."""
    chunks = []
    try:
        while data := sock.recv(65536):
            chunks.append(data)
    except (ConnectionResetError, TimeoutError):
        pass
    return b"".join(chunks)


def post(server: LiveServer, path: str, head: str, body: bytes) -> bytes:
    with connect(server) as sock:
        request = f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n{head}\r\n".encode() + body
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):
            sock.sendall(request)  # refused, maybe, while the body was still being sent
        return answer(sock)


def test_headers_over_the_limit_are_refused_and_the_connection_closed(bounded):
    ok = raw_request(bounded.port, "/api/health", headers={"X-Small": "a" * 1000})
    assert ok.status == 200
    with connect(bounded) as sock:
        start = time.monotonic()
        big = "a" * 64 * 1024
        sock.sendall(f"GET /api/health HTTP/1.1\r\nHost: x\r\nX-Big: {big}\r\n".encode())
        reply = answer(sock)
    assert reply.startswith(b"HTTP/1.1 400"), reply[:80]
    assert time.monotonic() - start < HEADER_TIMEOUT, "refused at once, not timed out"


def test_a_declared_body_over_the_limit_is_refused_before_any_route_runs(bounded):
    before = participants(bounded)
    head = "Content-Type: application/json\r\nContent-Length: 10000000\r\n"
    reply = post(bounded, f"/api/studies/{SLUG}/participants", head, b'{"language": "en"}')
    assert reply.startswith(b"HTTP/1.1 413"), reply[:80]
    assert b"body_too_large" in reply
    assert participants(bounded) == before


def test_a_streamed_body_is_counted_and_refused_past_the_limit(bounded):
    before = participants(bounded)
    chunk = b"x" * 16 * 1024
    chunks = b"".join(b"%x\r\n%s\r\n" % (len(chunk), chunk) for _ in range(8)) + b"0\r\n\r\n"
    head = "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n"
    reply = post(bounded, f"/api/studies/{SLUG}/participants", head, chunks)
    assert reply.startswith(b"HTTP/1.1 413"), reply[:80]
    assert participants(bounded) == before


def test_a_form_page_that_is_too_large_gets_a_message_and_nobody_is_created(bounded):
    before = participants(bounded)
    body = b"language=en&pid=" + b"p" * (2 * MAX_BODY)
    head = (
        "Content-Type: application/x-www-form-urlencoded\r\nAccept-Language: de\r\n"
        f"Content-Length: {len(body)}\r\n"
    )
    reply = post(bounded, f"/s/{SLUG}/join", head, body)
    assert reply.startswith(b"HTTP/1.1 413"), reply[:80]
    text = html.unescape(reply.decode("utf-8", "replace"))
    assert t("de", "unavailable.body_too_large") in text
    assert t("de", "errors.body_too_large", max=MAX_BODY // 1024) in text
    assert participants(bounded) == before


def test_a_body_sent_one_chunk_a_second_is_cut_off(bounded):
    before = participants(bounded)
    with connect(bounded) as sock:
        sock.sendall(
            f"POST /api/studies/{SLUG}/participants HTTP/1.1\r\nHost: x\r\n"
            "Content-Type: application/json\r\nContent-Length: 100\r\n\r\n{".encode()
        )
        start = time.monotonic()
        reply = b""
        while time.monotonic() - start < 3 * HEADER_TIMEOUT and not reply:
            time.sleep(0.5)
            try:
                sock.sendall(b" ")
                sock.settimeout(0.01)
                reply = sock.recv(65536)
            except TimeoutError:
                continue
            except (BrokenPipeError, ConnectionResetError):
                break
    assert reply.startswith(b"HTTP/1.1 408"), reply[:80]
    assert participants(bounded) == before


def slow_headers(server: LiveServer, seconds: float) -> tuple[bytes, float]:
    """Send a request head one byte every 0.5 s for up to ``seconds``; what came back and when
    the server closed (``seconds`` if it did not)."""
    head = b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + b"a" * 1000
    with connect(server) as sock:
        sock.settimeout(0.5)
        start = time.monotonic()
        for byte in head:
            if time.monotonic() - start > seconds:
                return b"", seconds
            try:
                sock.sendall(bytes([byte]))
                data = sock.recv(65536)
                return data, time.monotonic() - start  # an answer, or b"": closed
            except TimeoutError:
                continue
            except (BrokenPipeError, ConnectionResetError):
                return b"", time.monotonic() - start
    return b"", seconds


def test_headers_sent_one_byte_at_a_time_are_cut_off_at_the_deadline(bounded):
    reply, closed_after = slow_headers(bounded, seconds=4 * HEADER_TIMEOUT)
    assert closed_after < 2 * HEADER_TIMEOUT, "the server waited for the slow client"
    assert reply.startswith(b"HTTP/1.1 408") or reply == b""


def test_a_connection_that_sends_nothing_is_closed_at_the_deadline(bounded):
    with connect(bounded) as sock:
        start = time.monotonic()
        sock.settimeout(4 * HEADER_TIMEOUT)
        try:
            reply = sock.recv(65536)
        except TimeoutError:
            reply = None
        assert reply is not None, "the idle connection was kept"
        assert time.monotonic() - start < 2 * HEADER_TIMEOUT


def test_beyond_the_connection_cap_new_requests_get_503_until_idle_ones_are_closed(bounded):
    idle = [connect(bounded) for _ in range(MAX_CONNECTIONS)]
    try:
        time.sleep(0.3)
        refused = raw_request(bounded.port, "/api/health")
        assert refused.status == 503
    finally:
        for sock in idle:
            sock.close()
    deadline = time.monotonic() + 10
    while (status := raw_request(bounded.port, "/api/health").status) != 200:
        assert time.monotonic() < deadline, status
        time.sleep(0.2)


def test_a_request_within_the_limits_still_goes_through(bounded):
    head = "Content-Type: application/json\r\nContent-Length: 18\r\n"
    before = participants(bounded)
    joined = post(bounded, f"/api/studies/{SLUG}/participants", head, b'{"language": "en"}')
    assert joined.startswith(b"HTTP/1.1 201"), joined[:80]
    assert participants(bounded) == before + 1


def test_the_descriptor_soft_limit_is_raised_to_the_hard_limit():
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    lowered = min(soft, 256)
    resource.setrlimit(resource.RLIMIT_NOFILE, (lowered, hard))
    try:
        raised = raise_descriptor_limit()
        assert resource.getrlimit(resource.RLIMIT_NOFILE)[0] == raised
        assert raised == (hard if hard != resource.RLIM_INFINITY else max(lowered, 1 << 20))
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))
