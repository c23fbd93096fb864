"""Fixtures for the dashboard tests: an app on a fresh database, an admin, a client."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from server.admin.accounts import create_admin
from server.app import create_app
from server.settings import Settings
from tests.database import database_settings

USERNAME = "researcher"
PASSWORD = "correct horse battery"


def make_app(db_path: Path, **overrides: Any) -> Any:
    """The server app without its lifespan (no workers): the dashboard needs only the database."""
    settings = Settings(**database_settings(db_path), seed_demo=False, workers=1, **overrides)
    app = create_app(settings)
    app.state.db.call(create_admin, USERNAME, PASSWORD)
    return app


def form_csrf(html: str) -> str:
    """The CSRF token in a page's hidden field."""
    match = re.search(r'name="csrf_token" value="([^"]+)"', html)
    assert match, "the page has no CSRF field"
    return match.group(1)


def log_in(client: TestClient, username: str = USERNAME, password: str = PASSWORD) -> Any:
    """Fill in the login form; returns the response (not followed)."""
    token = form_csrf(client.get("/admin/login").text)
    return client.post(
        "/admin/login",
        data={"username": username, "password": password, "csrf_token": token},
        follow_redirects=False,
    )


@pytest.fixture
def app(tmp_path: Path) -> Iterator[Any]:
    """A fresh app and database per test."""
    made = make_app(tmp_path / "coachable.db")
    yield made
    made.state.db.close()


@pytest.fixture
def admin_client(app: Any) -> TestClient:
    """A client logged in as the admin; ``client.csrf`` holds the session's CSRF token."""
    client = TestClient(app)
    assert log_in(client).status_code == 303
    client.csrf = form_csrf(client.get("/admin").text)
    return client
