"""Secrets the server hands out cannot be guessed, and none of them ends up in a log."""

from __future__ import annotations

import logging
import math
import string

from fastapi.testclient import TestClient
from sqlalchemy import select

from server.admin.accounts import open_session
from server.db.models import AdminAccount, AdminSession, Study
from server.participants.service import create_participant
from server.security import new_token
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf, log_in
from tests.security.conftest import STUDY

URL_SAFE = frozenset(string.ascii_letters + string.digits + "-_")
"""The alphabet of ``secrets.token_urlsafe``: 64 symbols, so 6 bits a character."""
BITS_PER_CHAR = math.log2(len(URL_SAFE))
MANY = 1000
JOINED = 100
"""Participants and sessions made through the server's own functions (1000 would take long)."""


def assert_unguessable(tokens: list[str]) -> None:
    """All different, from the URL-safe alphabet, at least 128 bits each."""
    assert len(set(tokens)) == len(tokens)
    for token in tokens:
        assert set(token) <= URL_SAFE, token
        # 32 random bytes are 43 characters: 43 × 6 = 258 ≥ 128.
        assert len(token) * BITS_PER_CHAR >= 128, token
        assert len(token) == 43, token


def test_the_servers_secrets_are_unguessable():
    assert BITS_PER_CHAR == 6
    assert_unguessable([new_token() for _ in range(MANY)])


def test_participant_tokens_are_unguessable(guarded_app):
    def join_many(session):
        study = session.scalar(select(Study).where(Study.slug == STUDY))
        return [create_participant(session, study)[1] for _ in range(JOINED)]

    tokens = guarded_app.state.db.call(join_many)
    assert len(tokens) == JOINED
    joined = TestClient(guarded_app).post(f"/api/studies/{STUDY}/participants", json={})
    assert_unguessable([*tokens, joined.json()["token"]])


def test_admin_sessions_and_their_csrf_tokens_are_unguessable(app):
    def open_many(session):
        account = session.scalar(select(AdminAccount).where(AdminAccount.username == USERNAME))
        cookies = [open_session(session, account.id, 0.0, 3600.0) for _ in range(JOINED)]
        session.flush()
        return cookies, list(session.scalars(select(AdminSession.csrf_token)))

    cookies, csrf_tokens = app.state.db.call(open_many)
    assert len(cookies) == len(csrf_tokens) == JOINED
    assert_unguessable(cookies)
    assert_unguessable(csrf_tokens)
    assert not set(cookies) & set(csrf_tokens)


def test_a_login_logs_neither_the_password_nor_the_session(app, caplog):
    caplog.set_level(logging.DEBUG)
    client = TestClient(app)
    wrong = "a mistyped password"
    assert log_in(client, USERNAME, wrong).status_code == 401
    assert log_in(client, "nobody", PASSWORD).status_code == 401
    assert log_in(client).status_code == 303
    csrf = form_csrf(client.get("/admin").text)
    session = client.cookies.get("coachable_admin")
    text = "\n".join(f"{r.getMessage()} {r.args!r} {r.exc_text or ''}" for r in caplog.records)
    for secret in (PASSWORD, wrong, session, csrf):
        assert secret not in text
