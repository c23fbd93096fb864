"""Who may do what: every dashboard route behind a session, every change behind its CSRF token.

The routes are read from the app, so a route added without ``CurrentAdmin`` fails here.
"""

from __future__ import annotations

import pytest
from fastapi import APIRouter, FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from server.admin.accounts import create_admin, open_session
from server.admin.deps import COOKIE, CSRF_HEADER
from server.db.models import AdminAccount, Participant, Study
from server.security import new_token
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf, log_in, make_app
from tests.security.conftest import (
    STATE_CHANGING,
    STUDY,
    app_routes,
    dashboard_routes,
    fill_path,
    form_fields,
)

LOGIN = "/admin/login"
SESSION_S = 12 * 3600
"""The default ``admin_session_hours`` (12) in seconds: 43 200."""


class Clock:
    """The server's clock, set by the test."""

    def __init__(self, t: float) -> None:
        self.t = t

    def now(self) -> float:
        return self.t


def refused_without_session(client: TestClient, method: str, path: str) -> str | None:
    """Why the request was let through without a session, or None if it was refused."""
    response = client.request(method, path, follow_redirects=False)
    if path.startswith("/api/"):
        return None if response.status_code == 401 else f"answered {response.status_code}"
    if response.status_code == 303 and response.headers.get("location") == LOGIN:
        return None
    return f"answered {response.status_code} {response.headers.get('location', '')}"


def unprotected(app: FastAPI) -> list[tuple[str, str, str]]:
    """(method, path, what happened) of each dashboard route that a stranger gets through.

    The dashboard's sockets are tried against a running server (``test_live_server``).
    """
    client = TestClient(app)
    found = []
    for method, template, route in dashboard_routes(app):
        if method == "WEBSOCKET":
            continue
        path = fill_path(template, route)
        why = refused_without_session(client, method, path)
        if why is not None:
            found.append((method, path, why))
    return found


def test_every_dashboard_route_refuses_a_stranger(guarded_app):
    routes = dashboard_routes(guarded_app)
    methods = {method for method, _, _ in routes}
    assert {"GET", "POST"} <= methods
    assert len(routes) >= 12, "the dashboard's routes were not all found"
    assert unprotected(guarded_app) == []


def test_a_route_added_without_the_login_dependency_is_caught(tmp_path):
    app = make_app(tmp_path / "leaky.db")
    leaky = APIRouter()

    @leaky.post("/api/admin/studies/{slug}/purge")
    async def purge(slug: str) -> dict[str, str]:
        return {"purged": slug}

    @app.get("/admin/studies/{slug}/secrets")
    async def secrets_page(slug: str) -> dict[str, str]:
        return {"study": slug}

    sub = FastAPI(openapi_url=None, docs_url=None, redoc_url=None)

    @sub.get("/report")
    async def report() -> dict[str, str]:
        return {"report": "everything"}

    app.include_router(leaky)
    app.mount("/admin/reports", sub)
    leaks = unprotected(app)
    assert sorted((method, path) for method, path, _ in leaks) == [
        ("GET", "/admin/reports/report"),
        ("GET", f"/admin/studies/{STUDY}/secrets"),
        ("POST", f"/api/admin/studies/{STUDY}/purge"),
    ]
    assert all(why.startswith("answered 200") for _, _, why in leaks)
    app.state.db.close()


def study_state(app) -> tuple[bool, int]:
    """Whether the test study is open, and how many studies there are."""

    def load(session):
        is_open = session.scalar(select(Study.is_open).where(Study.slug == STUDY))
        return is_open, session.scalar(select(func.count(Study.id)))

    return app.state.db.call(load)


def test_every_change_needs_the_sessions_csrf_token(guarded_app, admin_client):
    other = TestClient(guarded_app)
    guarded_app.state.db.call(create_admin, "second", PASSWORD)
    assert log_in(other, "second", PASSWORD).status_code == 303
    others_token = form_csrf(other.get("/admin").text)
    changes = [
        (method, fill_path(path, route), form_fields(route))
        for method, path, route in dashboard_routes(guarded_app)
        if method in STATE_CHANGING
    ]
    assert {path for _, path, _ in changes} >= {"/admin/logout", f"/admin/studies/{STUDY}/open"}
    before = study_state(guarded_app)
    for method, path, fields in changes:
        attempts = {
            "no token": ({}, {}),
            "forged field": ({"csrf_token": new_token()}, {}),
            "forged header": ({}, {CSRF_HEADER: new_token()}),
            "empty header": ({}, {CSRF_HEADER: ""}),
            "another session's token": ({"csrf_token": others_token}, {}),
        }
        for name, (extra, headers) in attempts.items():
            response = admin_client.request(
                method, path, data={**fields, **extra}, headers=headers, follow_redirects=False
            )
            assert response.status_code == 403, (method, path, name, response.status_code)
    assert study_state(guarded_app) == before == (True, 1)
    assert admin_client.get("/admin").status_code == 200, "the session survived every attempt"
    # With the right token the same well-formed request goes through.
    close = admin_client.post(
        f"/admin/studies/{STUDY}/open",
        data={"is_open": "false", "csrf_token": admin_client.csrf},
        follow_redirects=False,
    )
    assert close.status_code == 303 and study_state(guarded_app) == (False, 1)


@pytest.mark.parametrize("site", ["cross-site", "same-site"])
def test_a_browser_request_from_another_site_changes_nothing(guarded_app, admin_client, site):
    marked = {"Sec-Fetch-Site": site}
    writes = [
        (method, fill_path(path, route))
        for path, route in app_routes(guarded_app.routes)
        for method in sorted(getattr(route, "methods", None) or ())
        if method in STATE_CHANGING
    ]
    assert ("POST", f"/s/{STUDY}/join") in writes and ("POST", "/admin/login") in writes
    for method, path in writes:
        response = admin_client.request(
            method,
            path,
            data={"csrf_token": admin_client.csrf, "language": "en"},
            headers=marked,
            follow_redirects=False,
        )
        assert response.status_code == 403, (method, path, response.status_code)
        assert "other sites" in response.text
    joined = guarded_app.state.db.call(lambda s: s.scalar(select(func.count(Participant.id))))
    assert joined == 0 and study_state(guarded_app) == (True, 1)
    same_origin = admin_client.post(
        f"/s/{STUDY}/join", data={"language": "en"}, headers={"Sec-Fetch-Site": "same-origin"}
    )
    assert same_origin.status_code == 200
    assert guarded_app.state.db.call(lambda s: s.scalar(select(func.count(Participant.id)))) == 1


def session_cookie(app, opened_at: float) -> str:
    """A dashboard cookie of a session that started at ``opened_at`` (server seconds)."""

    def start(session):
        account = session.scalar(select(AdminAccount).where(AdminAccount.username == USERNAME))
        return open_session(session, account.id, opened_at, SESSION_S)

    return app.state.db.call(start)


def flipped(token: str) -> str:
    """``token`` with its first character changed."""
    return ("B" if token[0] == "A" else "A") + token[1:]


def admitted(app, cookie: str) -> bool:
    """Whether the dashboard lets ``cookie`` in (API and page)."""
    client = TestClient(app)
    client.cookies.set(COOKIE, cookie)
    api = client.get("/api/admin/studies").status_code
    page = client.get("/admin", follow_redirects=False)
    assert (api == 200) == (page.status_code == 200), (api, page.status_code)
    if page.status_code != 200:
        assert api == 401 and page.headers["location"] == LOGIN
    return api == 200


def test_forged_or_tampered_admin_cookies_are_refused(app):
    app.state.clock = Clock(1_000_000.0)
    valid = session_cookie(app, 1_000_000.0)
    assert admitted(app, valid)
    for forged in (new_token(), flipped(valid), valid[:-1], valid + "A", "", "x" * 10_000):
        assert not admitted(app, forged), forged[:50]
    assert admitted(app, valid), "the real cookie still works"


def test_a_session_expires_after_its_lifetime(app):
    app.state.clock = Clock(1_000_000.0)
    cookie = session_cookie(app, 1_000_000.0)
    app.state.clock.t = 1_000_000.0 + SESSION_S - 1  # 43 199 s later: still open
    assert admitted(app, cookie)
    app.state.clock.t = 1_000_000.0 + SESSION_S  # 43 200 s: the cookie's Max-Age is over
    assert not admitted(app, cookie)


def test_a_deleted_accounts_session_is_refused(app):
    app.state.clock = Clock(1_000_000.0)
    cookie = session_cookie(app, 1_000_000.0)
    assert admitted(app, cookie)

    def delete_account(session):
        session.delete(
            session.scalar(select(AdminAccount).where(AdminAccount.username == USERNAME))
        )

    app.state.db.call(delete_account)
    assert not admitted(app, cookie)


def test_a_failed_login_does_not_tell_whether_the_name_exists(app):
    client = TestClient(app)
    unknown = log_in(client, "nobody-of-that-name", PASSWORD)
    wrong = log_in(client, USERNAME, "not the password at all")
    assert unknown.status_code == wrong.status_code == 401
    assert unknown.text.replace(form_csrf(unknown.text), "") == wrong.text.replace(
        form_csrf(wrong.text), ""
    )
    assert "wrong name or password" in wrong.text


def test_the_login_page_shows_no_text_from_its_address(app):
    page = TestClient(app).get("/admin/login", params={"error": "Call 555-0100 to unlock"})
    assert page.status_code == 200 and "555-0100" not in page.text
