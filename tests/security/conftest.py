"""Fixtures for the security tests: the dashboard's app and client, one server on loopback.

The app, the logged-in client and the browser come from the dashboard's and the browser tests'
fixtures; the routes are read from the app itself, so a route added later is checked too.
"""

from __future__ import annotations

import re
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from starlette.routing import Mount

from server.admin.accounts import create_admin
from server.analysis.charts import CHARTS
from tests.admin.conftest import PASSWORD, USERNAME, admin_client, app  # noqa: F401 (fixtures)
from tests.admin.test_access import flat_routes
from tests.server.conftest import LiveServer, add_study, fast_condition, start_server
from tests.web.conftest import browser  # noqa: F401 (fixture)

STUDY = "guarded"
"""The study every security test's app holds."""
PUBLIC = {"/admin/login"}
"""The only dashboard paths open without a session."""
STATE_CHANGING = ("POST", "PUT", "PATCH", "DELETE")


def app_routes(routes: list[Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(full path, route) of every route: included routers opened, mounted apps walked into.

    A mount whose app has no routes of its own (the static files) is yielded as itself.
    """
    for path, route in flat_routes(routes, prefix):
        inner = route.routes if isinstance(route, Mount) else []
        if inner:
            yield from app_routes(inner, path)
        else:
            yield path, route


def is_dashboard_path(path: str) -> bool:
    """True for the dashboard: pages ``/admin``, API ``/api/admin``, sockets ``/ws/admin``."""
    return "admin" in path.split("/")[1:3]


def dashboard_routes(target: Any) -> list[tuple[str, str, Any]]:
    """(method, path template, route) of every dashboard route of app ``target`` but the login.

    A WebSocket route has the method ``WEBSOCKET``.
    """
    found = []
    for path, route in app_routes(target.routes):
        if path in PUBLIC or not is_dashboard_path(path):
            continue
        if isinstance(route, Mount):
            found.append(("GET", path + "/{path}", route))
            continue
        for method in sorted(getattr(route, "methods", None) or {"WEBSOCKET"}):
            found.append((method, path, route))
    return found


def fill_path(path: str, route: Any) -> str:
    """``path`` with its parameters filled in: the test study, a chart, page 0, id 1."""
    convertors = getattr(route, "param_convertors", {})
    values = {"slug": STUDY, "name": next(iter(CHARTS)), "index": "0"}

    def value(match: re.Match[str]) -> str:
        name = match.group(1)
        if name in values:
            return values[name]
        if name == "id" or name.endswith("_id"):
            return "1"
        kind = type(convertors.get(name)).__name__
        return {"IntegerConvertor": "0", "FloatConvertor": "0.5"}.get(kind, "x")

    return re.sub(r"\{(\w+)(?::\w+)?\}", value, path)


def form_fields(route: Any) -> dict[str, str]:
    """A well-formed value for each form field of ``route`` (so only the CSRF check can fail)."""
    dependant = getattr(route, "dependant", None)
    names = [field.name for field in dependant.body_params] if dependant else []
    plausible = {"new_slug": f"{STUDY}-copy", "new_name": "Copy", "is_open": "false"}
    return {name: plausible.get(name, "x") for name in names}


@dataclass
class RawResponse:
    """What a server sent back: status, headers (lower-case names), body."""

    status: int
    headers: dict[str, str]
    body: bytes


def raw_request(
    port: int, target: str, method: str = "GET", headers: dict[str, str] | None = None
) -> RawResponse:
    """Send ``target`` byte for byte (no client normalises its dots) to the server on loopback."""
    lines = [f"{method} {target} HTTP/1.1", f"Host: 127.0.0.1:{port}", "Connection: close"]
    lines += [f"{name}: {value}" for name, value in (headers or {}).items()]
    with socket.create_connection(("127.0.0.1", port), timeout=60) as sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode("latin-1"))
        chunks = []
        while data := sock.recv(65536):
            chunks.append(data)
    head, _, body = b"".join(chunks).partition(b"\r\n\r\n")
    status_line, *header_lines = head.decode("latin-1").split("\r\n")
    parsed = {}
    for line in header_lines:
        name, _, value = line.partition(":")
        parsed[name.strip().lower()] = value.strip()
    return RawResponse(int(status_line.split()[1]), parsed, body)


@pytest.fixture
def guarded_app(app: Any) -> Any:  # noqa: F811 (the fixture imported above)
    """The dashboard's app with the study ``guarded`` in it."""
    add_study(app.state.db, STUDY, fast_condition())
    return app


@pytest.fixture(scope="package")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """One uvicorn on loopback for the package, with an admin account and the test study."""
    running = start_server(tmp_path_factory.mktemp("security") / "coachable.db")
    running.db.call(create_admin, USERNAME, PASSWORD)
    add_study(running.db, STUDY, fast_condition(step_wait_ms=40, episodes_per_run=1))
    yield running
    running.stop()
