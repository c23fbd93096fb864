"""The security headers on every kind of response, and the cookies' attributes."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.security import MATPLOTLIB_SVG_STYLE, style_hash
from tests.admin.conftest import log_in, make_app
from tests.security.conftest import STUDY
from tests.server.conftest import add_study, fast_condition

PARTICIPANT_POLICY = {
    "default-src": "'self'",
    "script-src": "'self'",
    "style-src": "'self'",
    "img-src": "'self' data: blob:",
    # The settings' address (host and port by default), never the request's Host header.
    "connect-src": "'self' ws://127.0.0.1:8000 wss://127.0.0.1:8000",
    "frame-ancestors": "'none'",
    "base-uri": "'none'",
    "form-action": "'self'",
    "object-src": "'none'",
}


def policy(response) -> dict[str, str]:
    """The response's Content-Security-Policy by directive."""
    directives = [
        d.strip().split(" ", 1) for d in response.headers["content-security-policy"].split(";")
    ]
    return {name: sources for name, sources in directives}


def assert_secured(response, where: str = "") -> None:
    """The headers every response carries, whatever it is."""
    where = where or str(response.url)
    h = response.headers
    assert h.get("x-content-type-options") == "nosniff", where
    assert h.get("x-frame-options") == "DENY", where
    assert h.get("referrer-policy") == "same-origin", where
    permissions = h.get("permissions-policy", "")
    assert "camera=()" in permissions and "microphone=()" in permissions, where
    csp = policy(response)
    assert csp["frame-ancestors"] == "'none'" and csp["object-src"] == "'none'", where
    assert "unsafe-inline" not in csp["script-src"] and "unsafe-eval" not in str(csp), where
    assert "strict-transport-security" not in h, f"{where}: HSTS only behind TLS"


def responses(client: TestClient) -> dict[str, object]:
    """One response of each kind, by name."""
    return {
        "study list (HTML)": client.get("/"),
        "participant page (HTML)": client.get(f"/s/{STUDY}"),
        "participant 404 page (HTML)": client.get("/s/no-such-study"),
        "API": client.get("/api/studies"),
        "API 404": client.get("/api/studies/no-such-study"),
        "API 422": client.post(f"/api/studies/{STUDY}/participants", json={"bogus": 1}),
        "API 401": client.get("/api/participant"),
        "static script": client.get("/static/training.js"),
        "static style": client.get("/static/study.css"),
        "unknown path 404": client.get("/no/such/thing"),
        "405": client.put("/api/studies"),
        "login page": client.get("/admin/login"),
        "redirect to login": client.get("/admin", follow_redirects=False),
        "refused path": client.get("/s/a\\b"),
    }


def test_every_kind_of_response_carries_the_security_headers(guarded_app):
    got = responses(TestClient(guarded_app))
    statuses = {name: r.status_code for name, r in got.items()}
    assert statuses == {
        "study list (HTML)": 200,
        "participant page (HTML)": 200,
        "participant 404 page (HTML)": 404,
        "API": 200,
        "API 404": 404,
        "API 422": 422,
        "API 401": 401,
        "static script": 200,
        "static style": 200,
        "unknown path 404": 404,
        "405": 405,
        "login page": 200,
        "redirect to login": 303,
        "refused path": 400,
    }
    for name, response in got.items():
        assert_secured(response, name)
        if not name.startswith(("login", "redirect")):
            assert policy(response) == PARTICIPANT_POLICY, name


def test_an_unexpected_error_carries_the_headers_too(tmp_path):
    app = make_app(tmp_path / "error.db")

    @app.get("/api/broken")
    async def broken() -> None:
        raise RuntimeError("a bug")

    response = TestClient(app, raise_server_exceptions=False).get("/api/broken")
    assert response.status_code == 500 and response.text == "Internal Server Error"
    assert_secured(response)
    assert response.headers["cache-control"] == "no-store"
    with pytest.raises(RuntimeError, match="a bug"):
        TestClient(app).get("/api/broken")  # still raised, so the server logs it
    app.state.db.close()


def test_the_dashboard_and_the_api_are_never_cached(guarded_app, admin_client):
    private = [
        admin_client.get("/admin"),
        admin_client.get(f"/admin/studies/{STUDY}"),
        admin_client.get(f"/admin/studies/{STUDY}/export.zip"),
        admin_client.get(f"/api/admin/studies/{STUDY}/results"),
        admin_client.get("/api/studies"),
        admin_client.get("/admin/login"),
    ]
    for response in private:
        assert response.status_code == 200, response.url
        assert response.headers["cache-control"] == "no-store", response.url
        assert_secured(response)
    static = admin_client.get("/static/study.css")
    assert "no-store" not in static.headers.get("cache-control", "") and static.headers["etag"]


def test_the_dashboard_allows_only_the_charts_inline_styles(guarded_app, admin_client):
    csp = policy(admin_client.get(f"/admin/studies/{STUDY}/results"))
    assert csp["script-src"] == "'self'"
    assert csp["style-src"] == f"'self' {style_hash(MATPLOTLIB_SVG_STYLE)}"
    assert csp["style-src-attr"] == "'unsafe-inline'"
    # The hash is the one a browser computes of matplotlib's <style> element (base64 SHA-256).
    assert (
        style_hash(MATPLOTLIB_SVG_STYLE) == "'sha256-2Iqu4MW0P4n79bqVmTDfLWhO8TS7MxwRJn7HVNDr7EQ='"
    )
    chart = admin_client.get(f"/admin/studies/{STUDY}/charts/curves.svg")
    assert chart.headers["content-type"].startswith("image/svg+xml")
    assert MATPLOTLIB_SVG_STYLE in chart.text
    svg = policy(chart)
    assert svg["default-src"] == "'none'" and "script-src" not in svg


def test_the_live_socket_is_allowed_only_to_the_public_address(tmp_path):
    app = make_app(tmp_path / "public.db", public_url="https://study.example.org/", behind_tls=True)
    response = TestClient(app, base_url="https://testserver").get("/")
    assert policy(response)["connect-src"] == "'self' wss://study.example.org"
    assert response.headers["strict-transport-security"] == "max-age=31536000"
    app.state.db.close()


def test_a_forged_host_header_cannot_add_to_the_policy(guarded_app):
    response = TestClient(guarded_app).get("/", headers={"Host": "x; script-src *"})
    assert policy(response)["script-src"] == "'self'"
    assert policy(response)["connect-src"] == "'self' ws://127.0.0.1:8000 wss://127.0.0.1:8000"


def cookie_attributes(header: str) -> dict[str, str]:
    """A Set-Cookie header's attributes by lower-case name (the first is the cookie itself)."""
    parts = [p.strip() for p in header.split(";")]
    return {p.split("=", 1)[0].lower(): (p.split("=", 1) + [""])[1] for p in parts[1:]}


def set_cookies(response) -> dict[str, dict[str, str]]:
    """Each cookie a response sets, with its attributes."""
    return {
        h.split("=", 1)[0]: cookie_attributes(h) for h in response.headers.get_list("set-cookie")
    }


@pytest.mark.parametrize("tls", [False, True])
def test_every_cookie_is_http_only_same_site_and_secure_behind_tls(tmp_path, tls):
    app = make_app(tmp_path / "cookies.db", behind_tls=tls)
    add_study(app.state.db, STUDY, fast_condition())
    client = TestClient(app, base_url="https://testserver" if tls else "http://testserver")
    cookies = set_cookies(client.get("/admin/login"))
    cookies |= set_cookies(log_in(client))
    joined = client.post(f"/s/{STUDY}/join", data={"language": "en"}, follow_redirects=False)
    cookies |= set_cookies(joined)
    assert set(cookies) == {"coachable_login_csrf", "coachable_admin", f"coachable-{STUDY}"}
    for name, attributes in cookies.items():
        assert "httponly" in attributes, name
        assert attributes["samesite"].lower() in ("lax", "strict"), name
        assert ("secure" in attributes) == tls, name
    assert cookies["coachable_admin"]["max-age"] == "43200"
    assert cookies[f"coachable-{STUDY}"]["path"] == f"/s/{STUDY}"
    app.state.db.close()
