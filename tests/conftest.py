"""The whole suite runs on SQLite or on PostgreSQL (``tests/database.py``).

``@pytest.mark.sqlite_only`` marks a test about the embedded SQLite file itself (WAL mode,
PRAGMAs, file locking); a PostgreSQL run skips it. The PostgreSQL databases the tests made are
dropped after each test module, once its servers are gone.
"""

from __future__ import annotations

import os

import pytest

from tests.database import ON_POSTGRES, SQLITE_ONLY, drop_databases

# The suite joins many participants from 127.0.0.1 within seconds, in servers it starts itself
# too (coachable serve); the join limit's own tests set their limits
# (tests/participants/test_join_limit.py).
os.environ.setdefault("COACHABLE_JOINS_PER_ADDRESS", "1000000")
os.environ.setdefault("COACHABLE_JOINS_PER_STUDY", "1000000")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", f"sqlite_only: a test {SQLITE_ONLY}")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not ON_POSTGRES:
        return
    for item in items:
        if item.get_closest_marker("sqlite_only") is not None:
            item.add_marker(pytest.mark.skip(reason=f"sqlite_only: {SQLITE_ONLY}"))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None):
    yield  # the module's fixtures, its servers among them, are finalized by now
    if ON_POSTGRES and (nextitem is None or nextitem.path != item.path):
        drop_databases()


def pytest_sessionfinish(session: pytest.Session) -> None:
    if ON_POSTGRES:
        drop_databases(in_use_too=True)
