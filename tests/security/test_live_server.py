"""Against uvicorn on loopback: raw paths that try to climb out, the live socket, the logs."""

from __future__ import annotations

import asyncio
import logging
import re

import httpx
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from server.live.protocol import CLOSE_POLICY
from server.live.sim_client import SimulatedPage
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf
from tests.security.conftest import STUDY, dashboard_routes, fill_path, raw_request
from tests.server.conftest import join_training

OUTSIDE = {
    b"BaseSettings": "server/settings.py",
    b"{% block": "a template next to web/static",
    b"root:x:0:0": "/etc/passwd",
}
"""A line of each file a climbing path aims at."""
STATIC_ESCAPES = [
    "/static/../templates/base.html",
    "/static/../../server/settings.py",
    "/static/../../../../../../../../etc/passwd",
    "/static/%2e%2e/%2e%2e/server/settings.py",
    "/static/%2E%2E%2F%2E%2E%2Fserver%2Fsettings.py",
    "/static/..%2f..%2fserver%2fsettings.py",
    "/static/%252e%252e/%252e%252e/server/settings.py",
    "/static/..\\..\\server\\settings.py",
    "/static/..%5c..%5cserver%5csettings.py",
    "/static//etc/passwd",
    "/static/%2fetc%2fpasswd",
    "/static/%2F..%2F..%2Fetc%2Fpasswd",
    "/static/study.css%00../../server/settings.py",
    "/static/./../templates/base.html",
]
PARAMETER_ESCAPES = ["..", "%2e%2e", "..%2f..%2fserver%2fsettings.py", "..\\..", "%2fetc%2fpasswd"]


def assert_nothing_leaked(response, target: str) -> None:
    """Refused (a 4xx status) and no line of a file outside what may be served."""
    assert 400 <= response.status < 500, (target, response.status)
    for marker, where in OUTSIDE.items():
        assert marker not in response.body, f"{target} served {where}"


def test_static_files_refuse_every_way_out(server):
    served = raw_request(server.port, "/static/study.css")
    assert served.status == 200 and b"font-family" in served.body, "the raw client works"
    assert served.headers["x-content-type-options"] == "nosniff"
    for target in STATIC_ESCAPES:
        response = raw_request(server.port, target)
        assert_nothing_leaked(response, target)
        if response.status == 400 and "content-security-policy" not in response.headers:
            # uvicorn itself refused the request line: nothing reached the app.
            assert b"Invalid HTTP request" in response.body, target


@pytest.fixture(scope="module")
def admin_cookie(server) -> str:
    """A dashboard session on the live server, as a Cookie header."""
    with httpx.Client(base_url=server.url, timeout=60) as client:
        token = form_csrf(client.get("/admin/login").text)
        response = client.post(
            "/admin/login",
            data={"username": USERNAME, "password": PASSWORD, "csrf_token": token},
        )
        assert response.status_code == 303 and response.headers["location"] == "/admin"
        return "; ".join(f"{name}={value}" for name, value in client.cookies.items())


def test_downloads_refuse_paths_that_climb_out(server, admin_cookie):
    cookie = {"Cookie": admin_cookie}
    downloads = [
        (path, route)
        for method, path, route in dashboard_routes(server.app)
        if method == "GET" and "{" in path
    ]
    assert any(path.endswith("export.zip") for path, _ in downloads)
    real = raw_request(server.port, f"/admin/studies/{STUDY}/export.zip", headers=cookie)
    assert real.status == 200 and real.body.startswith(b"PK"), "the session works"
    for template, route in downloads:
        for name in re.findall(r"\{(\w+)", template):
            for escape in PARAMETER_ESCAPES:
                one = re.sub(r"\{" + name + r"(?::\w+)?\}", lambda _, e=escape: e, template)
                target = fill_path(one, route)
                assert_nothing_leaked(raw_request(server.port, target, headers=cookie), target)


async def socket_answer(url: str, headers: dict[str, str] | None = None, wait: float = 60) -> str:
    """What a dashboard socket does when opened: ``refused`` (handshake or close 1008), else
    the first thing it sent within ``wait`` seconds or how it closed."""
    try:
        async with connect(url, additional_headers=headers, open_timeout=60) as ws:
            message = await asyncio.wait_for(ws.recv(), wait)
            return f"sent {message[:60]!r}"
    except InvalidStatus:
        return "refused"
    except ConnectionClosed as closed:
        code = closed.rcvd.code if closed.rcvd else None
        return "refused" if code == CLOSE_POLICY else f"closed with {code}"
    except TimeoutError:
        return "kept open without a word"


def test_every_dashboard_socket_needs_a_session_from_this_site(server, admin_cookie):
    sockets = [
        fill_path(path, route)
        for method, path, route in dashboard_routes(server.app)
        if method == "WEBSOCKET"
    ]
    assert sockets, "the dashboard's sockets were not found"
    ws_base = server.ws_url.removesuffix("/ws/live")
    cross_site = {"Cookie": admin_cookie, "Origin": "http://elsewhere.example"}
    for path in sockets:
        url = ws_base + path
        assert asyncio.run(socket_answer(url)) == "refused", path
        assert asyncio.run(socket_answer(url, {"Cookie": "coachable_admin=forged"})) == "refused"
        assert asyncio.run(socket_answer(url, cross_site)) == "refused", path
        # Logged in, the socket stays open (a view with nothing to show yet sends nothing).
        logged_in = asyncio.run(socket_answer(url, {"Cookie": admin_cookie}, wait=3))
        assert logged_in != "refused" and not logged_in.startswith("closed"), (path, logged_in)


@pytest.fixture
def all_logs(caplog):
    """Every record the server logs at INFO, its access log included."""
    access = logging.getLogger("uvicorn.access")
    level = access.level
    access.setLevel(logging.INFO)
    access.addHandler(caplog.handler)
    caplog.set_level(logging.INFO)
    yield caplog
    access.removeHandler(caplog.handler)
    access.setLevel(level)


def logged_text(caplog) -> str:
    """Everything the records say, their arguments included."""
    return "\n".join(f"{r.getMessage()} {r.args!r}" for r in caplog.records)


def test_the_live_socket_works_and_the_run_logs_no_token(server, all_logs):
    token = join_training(server.url, STUDY)
    with httpx.Client(base_url=server.url, timeout=60) as client:
        client.cookies.set(f"coachable-{STUDY}", token)
        page = client.get(f"/s/{STUDY}")
    assert page.status_code == 200 and "training" in page.text
    csp = page.headers["content-security-policy"]
    assert f"connect-src 'self' ws://127.0.0.1:{server.port}" in csp

    async def run() -> SimulatedPage:
        live = SimulatedPage(server.ws_url, token)
        await live.open()
        await live.wait_paint(lambda p: p.step >= 3, timeout=120)
        live.send({"type": "finish", "t": live.browser_time() * 1000})
        await live.wait_type("training_end", timeout=120)
        await live.close()
        return live

    live = asyncio.run(run())
    assert live.messages[0]["type"] == "welcome" and live.frames_received >= 3
    text = logged_text(all_logs)
    assert "/api/participant/pages/" in text, "the access log was captured"
    assert token not in text and token[:16] not in text


def test_a_login_over_http_logs_neither_password_nor_session(server, all_logs):
    with httpx.Client(base_url=server.url, timeout=60) as client:
        csrf = form_csrf(client.get("/admin/login").text)
        wrong = "a wrong password here"
        client.post(
            "/admin/login", data={"username": USERNAME, "password": wrong, "csrf_token": csrf}
        )
        client.post(
            "/admin/login", data={"username": USERNAME, "password": PASSWORD, "csrf_token": csrf}
        )
        session = client.cookies.get("coachable_admin")
    assert session
    text = logged_text(all_logs)
    assert "POST /admin/login" in text, "the access log was captured"
    for secret in (PASSWORD, wrong, session, csrf):
        assert secret not in text
