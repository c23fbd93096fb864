"""Anonymous joins are limited per client address and per study; a 429 creates nobody."""

from __future__ import annotations

import html
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select

from server.app import create_app
from server.db.models import Participant
from server.i18n import t
from server.participants.join_limit import JoinLimiter
from server.settings import Settings
from tests.database import database_settings
from tests.participants.conftest import Browser, add_study


@pytest.fixture
def limited(tmp_path) -> Iterator[Any]:
    """An app with the defaults' address limit (5 a minute) and a study limit of 8."""
    settings = Settings(
        **database_settings(tmp_path / "joins.db"),
        seed_demo=False,
        joins_per_address=5,
        joins_per_study=8,
        join_window_s=60,
    )
    app = create_app(settings)
    add_study(app, "popular", participant_cap=30)
    add_study(app, "other", participant_cap=30)
    yield app
    app.state.db.close()


def joined(app: Any) -> int:
    return app.state.db.call(lambda s: s.scalar(select(func.count(Participant.id))))


def from_address(app: Any, address: str) -> Browser:
    """A browser whose requests come from ``address``."""
    browser = Browser(app)
    browser.client = httpx.AsyncClient(
        transport=httpx.ASGITransport(app=app, client=(address, 40000)),
        base_url="http://study.test",
        headers={"Accept-Language": "en"},
    )
    return browser


def test_thirty_api_joins_from_one_address_create_five_participants_then_429(limited):
    browser = from_address(limited, "203.0.113.7")
    try:
        answers = [
            browser.post("/api/studies/popular/participants", json={"language": "en"})
            for _ in range(30)
        ]
    finally:
        browser.close()
    assert [r.status_code for r in answers] == [201] * 5 + [429] * 25
    refused = answers[-1]
    assert refused.json()["detail"]["code"] == "too_many_joins"
    assert 0 < int(refused.headers["retry-after"]) <= 60
    assert joined(limited) == 5


def test_the_study_limit_holds_against_many_addresses(limited):
    codes = []
    for i in range(12):
        browser = from_address(limited, f"198.51.100.{i}")
        try:
            r = browser.post("/api/studies/popular/participants", json={"language": "en"})
            codes.append(r.status_code)
        finally:
            browser.close()
    assert codes == [201] * 8 + [429] * 4
    # Another study is counted apart.
    browser = from_address(limited, "198.51.100.99")
    try:
        other = browser.post("/api/studies/other/participants", json={"language": "en"})
    finally:
        browser.close()
    assert other.status_code == 201
    assert joined(limited) == 9


def test_the_study_link_asks_to_wait_and_sets_no_cookie(limited):
    for _ in range(5):
        browser = from_address(limited, "192.0.2.1")
        try:
            assert browser.post("/s/popular/join", data={"language": "de"}).status_code == 200
        finally:
            browser.close()
    browser = from_address(limited, "192.0.2.1")
    try:
        refused = browser.post("/s/popular/join", data={"language": "de"})
        assert refused.status_code == 429
        assert t("en", "unavailable.too_many_joins") in html.unescape(refused.text)
        assert "retry-after" in refused.headers
        assert not browser.client.cookies, "no participant token was set"
    finally:
        browser.close()
    assert joined(limited) == 5


def test_the_window_slides_and_forgotten_addresses_are_swept():
    limiter = JoinLimiter(per_address=2, per_study=100, window_s=60)
    assert limiter.admit("a", "s", 0.0) == 0 and limiter.admit("a", "s", 10.0) == 0
    assert limiter.admit("a", "s", 20.0) == pytest.approx(40.0)  # the first join ages out at 60
    assert limiter.admit("a", "s", 60.5) == 0
    for i in range(2000):
        limiter.admit(f"x{i}", f"s{i}", 100.0 + i)
    # Swept every 1000 joins: what is left is at most that many joins' keys and the window's.
    assert len(limiter._joins) <= 2 * (1000 + 61)
