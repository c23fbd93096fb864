"""Fixtures for the server tests: a real database (``tests.database``), uvicorn on loopback,
participants."""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn

from server.app import create_app
from server.limits import connection_options
from server.settings import Settings
from server.studies.service import create_study
from server.studies.spec import ConditionSpec, StudySpec
from tests.database import database_settings


@dataclass
class LiveServer:
    """A running server: its app, address and database."""

    app: Any
    port: int
    server: uvicorn.Server
    thread: threading.Thread

    @property
    def url(self) -> str:
        """The HTTP base address."""
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws_url(self) -> str:
        """The live WebSocket's address."""
        return f"ws://127.0.0.1:{self.port}/ws/live"

    @property
    def db(self) -> Any:
        """The server's database."""
        return self.app.state.db

    def stop(self) -> None:
        """Stop uvicorn (and with it the workers) and wait for it."""
        self.server.should_exit = True
        self.thread.join(30)
        assert not self.thread.is_alive(), "the server did not stop"


def start_server(db_path: Path, lifespan: str = "auto", **overrides: Any) -> LiveServer:
    """uvicorn with a fresh app on a free loopback port, in a background thread.

    ``db_path`` names the database: the SQLite file, or on a PostgreSQL run the database made
    for it (``tests.database``); a second server on the same path finds the first one's data.
    ``lifespan="off"`` starts no workers and no live hub: a process quick to start for what
    needs only the database (the pre-session check, the pages).
    """
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    # The settings name the port, as `coachable serve` does: the pages' policy is built from it.
    defaults = {"seed_demo": False, "workers": 2, "grace_period": 3.0, "port": port}
    settings = Settings(**database_settings(db_path), **{**defaults, **overrides})
    app = create_app(settings)
    config = uvicorn.Config(
        app,
        log_level="warning",
        lifespan=lifespan,
        **settings.websocket_options,
        **connection_options(settings),
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the test server did not start")
        time.sleep(0.05)
    return LiveServer(app, port, server, thread)


@pytest.fixture(scope="module")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """One server per test module; each test makes its own study."""
    running = start_server(tmp_path_factory.mktemp("live") / "coachable.db")
    yield running
    running.stop()


def fast_condition(**fields: Any) -> ConditionSpec:
    """A Mountain Car condition fast enough for tests (fields override)."""
    base = {
        "name": "Advice",
        "env": "mountain_car",
        "algorithm": "advice",
        "interaction": "advice",
        "hyperparameters": {"a": {"alpha": 0.05}},
        "step_wait_ms": 25,
        "episodes_per_run": 2,
        "runs": 1,
        "familiarization": False,
        "resettable": True,
        "stoppable": True,
        "countdown_s": 0.1,
        "interaction_limit": None,
    }
    return ConditionSpec(**{**base, **fields})


def add_study(db: Any, slug: str, *conditions: ConditionSpec, evaluation_episodes: int = 0) -> None:
    """Store a study with ``conditions`` in fixed order; its runs are not evaluated unless
    ``evaluation_episodes`` says so (the evaluation tests ask for it)."""
    spec = StudySpec(
        slug=slug,
        name=slug,
        condition_order="fixed",
        conditions=list(conditions),
        evaluation={"episodes": evaluation_episodes},
    )
    db.call(create_study, spec)


DEMOGRAPHICS = {
    "gender": "female",
    "age": "21_29",
    "education": "bachelor",
    "rl_familiarity": "heard",
}
"""Answers that the default demographics form takes (every required question answered)."""


def join_training(base_url: str, slug: str, client: httpx.Client | None = None) -> str:
    """A new participant of ``slug``, moved on to the first training page; their token.

    ``client`` (one that keeps a browser's cookies, say) makes the requests if given.
    """
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(httpx.Client(base_url=base_url, timeout=30))
        r = client.post(f"/api/studies/{slug}/participants", json={"language": "en"})
        r.raise_for_status()
        token = r.json()["token"]
        headers = {"Authorization": f"Bearer {token}"}
        for page, answers in ((0, {"consent": True}), (1, DEMOGRAPHICS), (2, {})):
            r = client.post(
                f"/api/participant/pages/{page}", json={"answers": answers}, headers=headers
            )
            r.raise_for_status()
        assert r.json()["page"]["kind"] == "training"
    return token
