"""What a request's ``Host`` header cannot change, a withdrawal's error, the CDN-loaded API docs."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from server.admin.withdrawal import Mismatch, withdraw
from server.db.models import Participant
from tests.admin.conftest import form_csrf, log_in, make_app
from tests.admin.seed import seed_study
from tests.security.conftest import raw_request
from tests.security.test_headers import policy

EVIL = {"Host": "evil.example"}


def test_the_policy_names_the_configured_address_not_the_host_header(tmp_path):
    app = make_app(tmp_path / "csp.db", host="127.0.0.1", port=8123)
    try:
        for path in ("/", "/admin/login", "/no/such/page"):
            connect = policy(TestClient(app).get(path, headers=EVIL))["connect-src"]
            assert connect == "'self' ws://127.0.0.1:8123 wss://127.0.0.1:8123", path
    finally:
        app.state.db.close()


@pytest.mark.parametrize(
    ("path", "location"),
    [
        ("/admin/", "/admin"),
        ("/admin/login/", "/admin/login"),
        ("/static", "/static/"),
        ("/api/admin/studies/?x=1", "/api/admin/studies?x=1"),
    ],
)
def test_redirects_stay_on_this_server_whatever_the_host_header(app, path, location):
    response = TestClient(app).get(path, headers=EVIL, follow_redirects=False)
    assert response.status_code in (301, 302, 303, 307, 308)
    assert response.headers["location"] == location


def test_a_login_and_a_logout_redirect_relatively(app):
    client = TestClient(app, headers=EVIL)
    logged_in = log_in(client)
    assert logged_in.headers["location"] == "/admin"
    csrf = form_csrf(client.get("/admin").text)
    out = client.post("/admin/logout", data={"csrf_token": csrf}, follow_redirects=False)
    assert out.headers["location"] == "/admin/login"


def test_a_redirect_on_the_wire_is_relative(server):
    sent = raw_request(server.port, "/admin/", headers={})
    assert sent.status == 307 and sent.headers["location"] == "/admin"


def test_a_wrong_withdrawal_code_does_not_reveal_the_right_one(app, admin_client):
    db = app.state.db
    seed_study(db)
    pid = db.call(lambda s: s.scalar(select(Participant.id).where(Participant.code == "RESU0003")))
    with pytest.raises(Mismatch) as refused:  # what the page and the API say
        db.call(withdraw, pid, "resu0004")
    assert str(refused.value) == (
        "code: 'RESU0004' is not this participant's code; type the code they gave to confirm"
    )
    page = admin_client.post(
        f"/admin/participants/{pid}/withdraw",
        data={"code": "RESU0004", "csrf_token": admin_client.csrf},
    )
    assert page.status_code == 400
    error = re.search(r'data-testid="withdraw-error">([^<]*)<', page.text).group(1)
    assert "RESU0004" in error and "RESU0003" not in error


def test_the_cdn_loaded_api_docs_are_off_by_default(app):
    client = TestClient(app)
    assert client.get("/docs").status_code == 404
    assert client.get("/redoc").status_code == 404
    schema = client.get("/openapi.json")
    assert schema.status_code == 200 and schema.json()["info"]["title"] == "Coachable"


def test_a_setting_turns_the_api_docs_on(tmp_path):
    app = make_app(tmp_path / "docs.db", api_docs=True)
    try:
        docs = TestClient(app).get("/docs")
        assert docs.status_code == 200 and "swagger-ui" in docs.text
        assert "cdn.jsdelivr.net" in docs.headers["content-security-policy"]
        assert TestClient(app).get("/redoc").status_code == 200
    finally:
        app.state.db.close()
