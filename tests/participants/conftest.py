"""Fixtures for the participant pages: the app on a fresh database, a browser that keeps cookies."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from server.app import create_app
from server.settings import Settings
from server.studies.service import create_study
from server.studies.spec import ConditionSpec, StudySpec
from tests.database import database_settings

CONDITION = {
    "name": "Advice",
    "env": "mountain_car",
    "algorithm": "advice",
    "interaction": "advice",
    "hyperparameters": {"a": {"alpha": 0.05}},
    "episodes_per_run": 2,
    "runs": 1,
}

GAMES_FORM = {
    "id": "about_you",
    "languages": ["en", "de"],
    "title": {"en": "About your games", "de": "Über Ihre Spiele"},
    "questions": [
        {
            "id": "hours",
            "kind": "number",
            "label": {"en": "Hours of video games a week", "de": "Stunden Videospiele pro Woche"},
            "min": 0,
            "max": 100,
            "integer": True,
        }
    ],
}
"""A study's own form: one number question."""


class Browser:
    """One participant's browser talking to the app in-process: its cookies are kept."""

    def __init__(self, app: Any, accept_language: str = "en") -> None:
        self.runner = asyncio.Runner()
        self.client = httpx.AsyncClient(
            transport=httpx.ASGITransport(app=app),
            base_url="http://study.test",
            headers={"Accept-Language": accept_language},
        )

    def get(self, url: str, **kwargs: Any) -> httpx.Response:
        """GET ``url``, following redirects."""
        return self.runner.run(self.client.get(url, follow_redirects=True, **kwargs))

    def post(self, url: str, **kwargs: Any) -> httpx.Response:
        """POST ``url`` (a form when ``data``), following the redirect to the next page."""
        return self.runner.run(self.client.post(url, follow_redirects=True, **kwargs))

    def close(self) -> None:
        """Close the connection and the event loop."""
        self.runner.run(self.client.aclose())
        self.runner.close()


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """The study server's app without the demo study, one database per module (each test
    makes studies of its own)."""
    path = tmp_path_factory.mktemp("participants") / "coachable.db"
    made = create_app(Settings(**database_settings(path), seed_demo=False))
    yield made
    made.state.db.close()


@pytest.fixture
def browsers(app) -> Iterator[Any]:
    """Make browsers with ``browsers(lang)``; all are closed after the test."""
    made: list[Browser] = []

    def new(accept_language: str = "en") -> Browser:
        browser = Browser(app, accept_language)
        made.append(browser)
        return browser

    yield new
    for browser in made:
        browser.close()


def add_study(app: Any, slug: str, conditions: list[dict[str, Any]] | None = None, **fields: Any):
    """Store a study in fixed order with ``conditions`` (default: one Mountain Car advice)."""
    spec = StudySpec(
        slug=slug,
        name=f"Study {slug}",
        condition_order="fixed",
        conditions=[ConditionSpec(**{**CONDITION, **c}) for c in conditions or [{}]],
        **fields,
    )
    app.state.db.call(create_study, spec)
