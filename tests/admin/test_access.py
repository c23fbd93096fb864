"""Who reaches the dashboard: logins, sessions, CSRF tokens, the login rate limit."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient

from coachable.cli import main
from server.admin.accounts import check_password
from server.admin.login_limit import LoginLimit, claim_attempt
from server.db.models import AdminAccount
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf, log_in, make_app
from tests.database import database_arg
from tests.server.conftest import add_study, fast_condition

PUBLIC = {"/admin/login"}


def flat_routes(routes, prefix=""):
    """Every route under ``routes``, included routers opened (FastAPI includes them lazily)."""
    for route in routes:
        included = getattr(route, "original_router", None)
        if included is not None:
            yield from flat_routes(included.routes, prefix + route.include_context.prefix)
        else:
            yield prefix + getattr(route, "path", ""), route


def admin_routes(app):
    """(method, path) of every dashboard route, with placeholders filled in."""
    found = []
    for path, route in flat_routes(app.routes):
        if path in PUBLIC or not path.startswith(("/admin", "/api/admin")):
            continue
        concrete = re.sub(r"\{[^}]+\}", "x", path)
        for method in sorted(getattr(route, "methods", None) or {"GET"}):
            if method != "HEAD":
                found.append((method, concrete))
    return found


def test_every_admin_route_refuses_a_request_without_login(app):
    routes = admin_routes(app)
    assert ("GET", "/admin") in routes and ("GET", "/api/admin/studies/x/results") in routes
    assert any(method == "POST" for method, _ in routes)
    client = TestClient(app)
    for method, path in routes:
        response = client.request(method, path, follow_redirects=False)
        if path.startswith("/api/"):
            assert response.status_code == 401, (method, path)
        else:
            assert response.status_code == 303, (method, path)
            assert response.headers["location"] == "/admin/login"


def test_login_sets_a_http_only_same_site_cookie_and_opens_the_dashboard(app):
    client = TestClient(app)
    response = log_in(client)
    assert response.status_code == 303 and response.headers["location"] == "/admin"
    cookie = response.headers["set-cookie"]
    assert "coachable_admin=" in cookie and "HttpOnly" in cookie and "SameSite=lax" in cookie
    assert "Secure" not in cookie
    page = client.get("/admin")
    assert page.status_code == 200 and USERNAME in page.text


def test_cookie_is_secure_behind_tls(tmp_path):
    app = make_app(tmp_path / "tls.db", behind_tls=True)
    cookie = log_in(TestClient(app, base_url="https://testserver")).headers["set-cookie"]
    assert "Secure" in cookie
    app.state.db.close()


def test_wrong_password_is_refused(app):
    client = TestClient(app)
    response = log_in(client, password="not the password")
    assert response.status_code == 401 and "wrong name or password" in response.text
    assert client.get("/api/admin/studies").status_code == 401


def test_password_is_stored_as_argon2_hash(app):
    account = app.state.db.call(lambda s: s.query(AdminAccount).one())
    assert account.password_hash.startswith("$argon2id$") and PASSWORD not in account.password_hash
    assert app.state.db.call(check_password, USERNAME, PASSWORD) is not None


def test_forged_or_missing_csrf_token_is_refused(admin_client):
    forged = admin_client.post(
        "/admin/logout", data={"csrf_token": "forged"}, follow_redirects=False
    )
    assert forged.status_code == 403
    missing = admin_client.post("/admin/logout", follow_redirects=False)
    assert missing.status_code == 403
    assert admin_client.get("/admin").status_code == 200, "the session survives a forged request"
    real = admin_client.post(
        "/admin/logout", data={"csrf_token": admin_client.csrf}, follow_redirects=False
    )
    assert real.status_code == 303
    assert admin_client.get("/api/admin/studies").status_code == 401


def test_login_form_needs_its_csrf_cookie(app):
    client = TestClient(app)
    form_csrf(client.get("/admin/login").text)
    response = client.post(
        "/admin/login", data={"username": USERNAME, "password": PASSWORD, "csrf_token": "forged"}
    )
    assert response.status_code == 403


def test_login_rate_limit_kicks_in_after_five_failures(app):
    client = TestClient(app)
    for _ in range(5):
        assert log_in(client, password="wrong password!").status_code == 401
    blocked = log_in(client)
    assert blocked.status_code == 429, "even the right password waits out the limit"
    assert int(blocked.headers["retry-after"]) > 0


def test_limiter_window_slides(app):
    limit = LoginLimit(attempts=2, window_s=60.0)
    claim = app.state.db.call
    assert claim(claim_attempt, "a", "x", 0.0, limit).wait == 0.0
    assert claim(claim_attempt, "a", "y", 10.0, limit).wait == 0.0
    assert claim(claim_attempt, "a", "z", 30.0, limit).wait == pytest.approx(30.0)
    assert claim(claim_attempt, "b", "w", 30.0, limit).wait == 0.0
    assert claim(claim_attempt, "a", "v", 60.5, limit).wait == 0.0


def test_participant_token_cannot_reach_admin_pages(app):
    add_study(app.state.db, "access", fast_condition())
    client = TestClient(app)
    joined = client.post("/api/studies/access/participants", json={"language": "en"})
    token = joined.json()["token"]
    bearer = {"Authorization": f"Bearer {token}"}
    assert client.get("/api/admin/studies", headers=bearer).status_code == 401
    client.cookies.set("coachable_admin", token)
    assert client.get("/api/admin/studies/access/results").status_code == 401
    assert client.get("/admin", follow_redirects=False).status_code == 303


def test_admin_create_command(tmp_path, monkeypatch, capsys):
    import io

    db = tmp_path / "cli.db"
    assert main(["db", "upgrade", "--db", database_arg(db)]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO("a long enough password\n"))
    assert main(["admin", "create", "alice", "--password-stdin", "--db", database_arg(db)]) == 0
    assert "alice" in capsys.readouterr().out
    monkeypatch.setattr("sys.stdin", io.StringIO("short\n"))
    assert main(["admin", "create", "bob", "--password-stdin", "--db", database_arg(db)]) == 2
    assert "password: needs at least 10" in capsys.readouterr().err
    app = make_app(tmp_path / "cli.db")
    assert app.state.db.call(check_password, "alice", "a long enough password") is not None
    app.state.db.close()
