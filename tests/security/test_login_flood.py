"""Logins under attack: hashing off the database thread, bounded, counted before it starts.

The app runs in-process behind httpx's ASGI transport, so that many logins are in flight at
once on one event loop, against a real SQLite file (or the test PostgreSQL database). argon2
is replaced by a recorder that notes which thread hashes and how many hashes run at once; its
hashes are cheap, and a fixed sleep (which, like argon2, releases the GIL) stands for the cost.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from argon2 import PasswordHasher
from sqlalchemy import text

from server.admin import accounts
from server.admin.accounts import create_admin
from server.app import create_app
from server.settings import Settings
from tests.admin.conftest import form_csrf
from tests.database import database_settings

ADA, ADA_PASSWORD = "ada", "correct horse battery"
BEA, BEA_PASSWORD = "bea", "staple gun elephant"


class RecordingHasher:
    """argon2 with cheap parameters, a fixed cost per hash, and a record of every hash."""

    def __init__(self, cost_s: float = 0.0) -> None:
        self.cheap = PasswordHasher(time_cost=1, memory_cost=64, parallelism=1)
        self.cost_s = cost_s
        self.threads: list[str] = []
        self.running = 0
        self.peak = 0
        self.finished = 0
        self.started = threading.Event()
        self.lock = threading.Lock()

    def _hashing(self) -> None:
        with self.lock:
            self.threads.append(threading.current_thread().name)
            self.running += 1
            self.peak = max(self.peak, self.running)
        self.started.set()
        time.sleep(self.cost_s)
        with self.lock:
            self.running -= 1
            self.finished += 1

    def hash(self, password: str) -> str:
        self._hashing()
        return self.cheap.hash(password)

    def verify(self, password_hash: str, password: str) -> bool:
        self._hashing()
        return self.cheap.verify(password_hash, password)

    def check_needs_rehash(self, password_hash: str) -> bool:
        return False


@pytest.fixture
def hasher(monkeypatch: pytest.MonkeyPatch) -> RecordingHasher:
    """The recorder in argon2's place; accounts made after this hash cheaply."""
    recorder = RecordingHasher()
    monkeypatch.setattr(accounts, "HASHER", recorder)
    return recorder


def login_app(db_path: Path, **overrides: Any) -> Any:
    """The server app (no lifespan, no workers) on ``db_path``; ``overrides`` of the settings."""
    settings = Settings(**database_settings(db_path), seed_demo=False, workers=1, **overrides)
    return create_app(settings)


@pytest.fixture
def apps() -> Iterator[list[Any]]:
    """Apps a test makes, closed after it."""
    made: list[Any] = []
    yield made
    for app in made:
        checks = getattr(app.state, "password_checks", None)
        if checks is not None:
            checks.close()
        app.state.db.close()


def with_accounts(app: Any, hasher: RecordingHasher) -> Any:
    """``app`` with the accounts ada and bea; the recorder forgets their hashing."""
    app.state.db.call(create_admin, ADA, ADA_PASSWORD)
    app.state.db.call(create_admin, BEA, BEA_PASSWORD)
    hasher.threads.clear()
    hasher.finished = hasher.peak = 0
    hasher.started.clear()
    return app


def client(app: Any, address: str = "10.0.0.1") -> httpx.AsyncClient:
    """A browser at ``address`` talking to ``app``."""
    transport = httpx.ASGITransport(app=app, client=(address, 50000))
    return httpx.AsyncClient(transport=transport, base_url="http://testserver")


async def log_in(browser: httpx.AsyncClient, username: str, password: str) -> httpx.Response:
    """Fill in and send the login form once."""
    token = form_csrf((await browser.get("/admin/login")).text)
    return await browser.post(
        "/admin/login", data={"username": username, "password": password, "csrf_token": token}
    )


async def flood(browser: httpx.AsyncClient, n: int, username: str = ADA) -> list[httpx.Response]:
    """``n`` wrong logins at once, all with the same form."""
    token = form_csrf((await browser.get("/admin/login")).text)
    data = [
        {"username": username, "password": f"wrong guess {i}", "csrf_token": token}
        for i in range(n)
    ]
    return list(await asyncio.gather(*(browser.post("/admin/login", data=d) for d in data)))


def statuses(responses: list[httpx.Response]) -> dict[int, int]:
    """How many responses had each status."""
    counted: dict[int, int] = {}
    for response in responses:
        counted[response.status_code] = counted.get(response.status_code, 0) + 1
    return counted


def test_no_password_is_hashed_on_the_database_thread_during_a_flood(tmp_path, hasher, apps):
    app = with_accounts(
        login_app(tmp_path / "flood.db", login_attempts=1000, login_hash_queue=100), hasher
    )
    apps.append(app)
    hasher.cost_s = 0.5
    n = 24

    async def scenario() -> tuple[list[httpx.Response], int]:
        async with client(app) as browser:
            flooding = asyncio.ensure_future(flood(browser, n))
            while not hasher.started.is_set():
                await asyncio.sleep(0.01)
            await asyncio.sleep(0.1)  # every login of the flood has reached the server
            assert await app.state.db.run(lambda s: s.execute(text("SELECT 1")).scalar()) == 1
            finished_by_then = hasher.finished
            return await flooding, finished_by_then

    responses, finished_by_then = asyncio.run(scenario())
    assert statuses(responses) == {401: n}
    assert len(hasher.threads) == n
    assert [name for name in hasher.threads if not name.startswith("coachable-login")] == []
    # On the database thread, the query would have waited for the hashes queued before it
    # (all n); now it waits for no hash at all. 10 hashes take 2.5 s of two threads.
    assert finished_by_then < 10


def test_logins_beyond_the_hashing_queue_are_refused_at_once(tmp_path, hasher, apps):
    app = login_app(
        tmp_path / "queue.db", login_attempts=1000, login_hash_threads=2, login_hash_queue=2
    )
    apps.append(with_accounts(app, hasher))
    hasher.cost_s = 0.3

    async def scenario() -> list[httpx.Response]:
        async with client(app) as browser:
            return await flood(browser, 20)

    responses = asyncio.run(scenario())
    counted = statuses(responses)
    assert set(counted) == {401, 429} and counted[401] <= 4, counted
    assert hasher.peak <= 2, "no more hashes at once than hashing threads"
    assert len(hasher.threads) == counted[401], "a refused login was not hashed"
    busy = [r for r in responses if r.status_code == 429]
    assert all("checking many logins" in r.text and int(r.headers["retry-after"]) > 0 for r in busy)


def test_simultaneous_wrong_logins_hash_at_most_the_limit(tmp_path, hasher, apps):
    app = with_accounts(login_app(tmp_path / "burst.db", login_attempts=5), hasher)
    apps.append(app)
    hasher.cost_s = 0.05

    async def scenario() -> tuple[list[httpx.Response], httpx.Response]:
        async with client(app) as browser:
            burst = await flood(browser, 20)
            return burst, await log_in(browser, ADA, ADA_PASSWORD)

    burst, right = asyncio.run(scenario())
    counted = statuses(burst)
    assert len(hasher.threads) <= 5
    assert counted.get(401, 0) == len(hasher.threads) and counted[429] == 20 - counted.get(401, 0)
    # The address is at its limit: even the right password is refused, and not hashed.
    assert right.status_code == 429 and int(right.headers["retry-after"]) > 0
    assert "too many failed logins" in right.text
    assert len(hasher.threads) <= 5


def test_logging_into_ones_own_account_does_not_clear_failures_against_another(
    tmp_path, hasher, apps
):
    app = with_accounts(login_app(tmp_path / "own.db", login_attempts=3), hasher)
    apps.append(app)

    async def scenario() -> list[int]:
        async with client(app) as browser:
            codes = [(await log_in(browser, BEA, "a guess at bea's")).status_code for _ in range(2)]
            codes.append((await log_in(browser, ADA, ADA_PASSWORD)).status_code)
            codes += [
                (await log_in(browser, BEA, "a guess at bea's")).status_code for _ in range(2)
            ]
            return codes

    assert asyncio.run(scenario()) == [401, 401, 303, 401, 429]


def test_an_account_is_locked_after_its_limit_from_any_number_of_addresses(tmp_path, hasher, apps):
    app = with_accounts(login_app(tmp_path / "spread.db", login_attempts=3), hasher)
    apps.append(app)

    async def scenario() -> list[int]:
        codes = []
        for address in ("10.0.0.1", "10.0.0.2", "10.0.0.3"):
            async with client(app, address) as browser:
                codes.append((await log_in(browser, f" {BEA.upper()} ", "a guess")).status_code)
        async with client(app, "10.0.0.4") as browser:
            codes.append((await log_in(browser, BEA, BEA_PASSWORD)).status_code)
            codes.append((await log_in(browser, ADA, ADA_PASSWORD)).status_code)
        return codes

    # bea is locked, also for her right password; the fourth address may still log in as ada.
    assert asyncio.run(scenario()) == [401, 401, 401, 429, 303]


def test_two_server_processes_on_one_database_share_the_count(tmp_path, hasher, apps):
    path = tmp_path / "shared.db"
    first = with_accounts(login_app(path, login_attempts=3), hasher)
    second = login_app(path, login_attempts=3)
    apps += [first, second]

    async def scenario() -> list[int]:
        codes = []
        for app in (first, second, first):
            async with client(app) as browser:
                codes.append((await log_in(browser, ADA, "a guess")).status_code)
        for app in (second, first):
            async with client(app) as browser:
                codes.append((await log_in(browser, ADA, ADA_PASSWORD)).status_code)
        return codes

    assert asyncio.run(scenario()) == [401, 401, 401, 429, 429]
