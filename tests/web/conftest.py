"""Fixtures for the browser tests: the study server on loopback and headless Chromium."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from typing import Any

import pytest

from tests.server.conftest import LiveServer, start_server

CHROMIUM = shutil.which("chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


@pytest.fixture(scope="module")
def web_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """One study server with a fresh database for the module. Its grace period is long: a
    reload the tests make is a pause of the episode, even where a busy machine takes seconds to
    load the page again (the grace period's expiry is tested in tests/server)."""
    running = start_server(tmp_path_factory.mktemp("web") / "coachable.db", grace_period=30.0)
    yield running
    running.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Debian's headless Chromium driven by Playwright."""
    if CHROMIUM is None:
        pytest.fail(
            "the browser tests need Chromium: `chromium` is not on PATH (make test installs it)"
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(
            executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS
        )
        yield launched
        launched.close()
