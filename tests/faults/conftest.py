"""Fixtures for the fault tests: a live server whose database gives up quickly, and the means to
cut a page's network, lock the database from another process and check the stored rows."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from server.live.sim_client import Press, SimulatedPage
from tests.server.conftest import LiveServer, add_study, fast_condition, join_training, start_server

BUSY_TIMEOUT = 0.2
"""Seconds the fault server's SQLite waits for a lock (the default is 10)."""


@pytest.fixture(scope="session")
def fault_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """One server for the fault tests: two workers, a short busy timeout, frequent step writes."""
    running = start_server(
        tmp_path_factory.mktemp("faults") / "coachable.db",
        db_busy_timeout_s=BUSY_TIMEOUT,
        db_retries=2,
        writer_interval=0.25,
    )
    yield running
    running.stop()


def new_participant(server: LiveServer, slug: str, **fields: Any) -> str:
    """A study ``slug`` with one fast condition (``fields`` override) and a participant on its
    training page; their token."""
    add_study(server.db, slug, fast_condition(**fields))
    return join_training(server.url, slug)


def cut_network(page: SimulatedPage) -> None:
    """The page's network goes away: the TCP connection is aborted, no close frame is sent, and
    whatever the page had not sent yet is lost with it."""
    page._ws.transport.abort()


def resend(page: SimulatedPage, press: Press) -> None:
    """Send an event again exactly as it was first sent (same id, time and frame)."""
    message = {"type": press.kind, "id": press.id, "t": press.t * 1000.0, **press.fields}
    if press.frame is not None:
        message["frame"] = press.frame
    page.send(message)


def acked(page: SimulatedPage) -> set[str]:
    """The ids of the events the page got an acknowledgement for."""
    return {m["id"] for m in page.messages if m["type"] == "ack"}


def answer(page: SimulatedPage, event_id: str, start: int = 0) -> Any:
    """Wait for the page's answer to event ``event_id``: its ack or an error about it."""
    return page.wait_for(lambda m: m.get("id") == event_id or m.get("ref") == event_id, 30, start)


def assert_steps_have_no_gap(episodes: dict[int, list[Any]], steps: dict[int, list[Any]]) -> None:
    """Every episode's step rows are numbered 0, 1, 2, ... with none missing or twice; an
    episode that ended has one row per step it counts."""
    for run_episodes in episodes.values():
        for episode in run_episodes:
            indices = [s.index for s in steps[episode.id]]
            assert indices == list(range(len(indices))), (episode.id, indices)
            if episode.outcome not in (None, "interrupted"):
                assert len(indices) == episode.steps, (episode.id, episode.outcome)


LOCKER = """
import sqlite3, sys
connection = sqlite3.connect(sys.argv[1], timeout=30, isolation_level=None)
connection.execute("BEGIN EXCLUSIVE")
print("locked", flush=True)
sys.stdin.readline()
connection.execute("COMMIT")
"""


class DatabaseLock:
    """Another process holding the SQLite file's write lock until ``release``."""

    def __init__(self, path: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-c", LOCKER, str(path)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        line = self.process.stdout.readline()
        if line.strip() != "locked":
            self.process.kill()
            raise RuntimeError(f"the database could not be locked: {line!r}")

    def release(self) -> None:
        """Commit the lock's empty transaction and end the process."""
        if self.process.poll() is None:
            self.process.stdin.write("\n")
            self.process.stdin.flush()
            self.process.wait(30)
