"""Floods of events far above human rates: refused with ``rate_limited`` and counted beyond 30 a
second (bursts of 60), the socket closed with 1008 beyond the abuse limit; the episode's
interaction limit still holds, and another participant trains on at its pace."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from sqlalchemy import select

from server.db.models import Participant
from server.live.connection import ABUSE, RateLimit
from server.live.sim_client import OracleBehaviour
from server.participants.service import token_hash
from tests.hostile.conftest import BackgroundPage, RawPage
from tests.server.conftest import LiveServer, add_study, fast_condition, join_training, start_server
from tests.server.test_live import run_rows

LIMIT = 10
"""The flooding participant's interaction limit per episode."""


def test_the_bucket_passes_a_burst_then_the_sustained_rate():
    bucket = RateLimit(rate=30.0, burst=60, now=100.0)
    assert [bucket.take(100.0) for _ in range(61)] == [True] * 60 + [False]
    # A quarter second later 30/s has put back 7.5 tokens: 7 events pass, half a token stays.
    assert [bucket.take(100.25) for _ in range(8)] == [True] * 7 + [False]
    assert bucket.tokens(100.25) == 0.5
    # A clock that went back refills nothing; ten seconds refill to the burst, no more.
    assert bucket.take(99.0) is False
    assert bucket.tokens(110.25) == 60.0


@dataclass
class Flood:
    """The server, the flooding participant and the one training alongside."""

    server: LiveServer
    token: str
    other: BackgroundPage
    other_token: str


@pytest.fixture(scope="module")
def flood(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flood]:
    """A server at the default limits, with both participants training."""
    server = start_server(tmp_path_factory.mktemp("flood") / "coachable.db")
    settings = server.app.state.settings
    assert (settings.ws_event_rate, settings.ws_event_burst, settings.ws_abuse_limit) == (
        30.0,
        60,
        120,
    )
    tamer = fast_condition(
        name="TAMER",
        algorithm="tamer",
        interaction="feedback",
        hyperparameters={},
        interaction_limit=LIMIT,
        episodes_per_run=3,
    )
    add_study(server.db, "flood", tamer)
    add_study(server.db, "calm", fast_condition(episodes_per_run=10))
    token, other_token = join_training(server.url, "flood"), join_training(server.url, "calm")
    behaviour = OracleBehaviour("mountain_car", ("advice",), 0.1, seed=3)
    other = BackgroundPage(server.ws_url, other_token, behaviour=behaviour, seed=3)
    other.run(other.page.open())
    other.run(other.page.wait_paint(lambda p: True))
    yield Flood(server, token, other, other_token)
    other.stop()
    server.stop()


def server_connection(flood: Flood) -> Any:
    """The server's side of the flooding participant's socket (its counters), once the page's
    hello has attached it (a frame seen by the page is not yet proof on a loaded machine)."""
    with flood.server.db.sessions() as session:
        pid = session.scalar(
            select(Participant.id).where(Participant.token_hash == token_hash(flood.token))
        )
    deadline = time.monotonic() + 30
    while True:
        session = flood.server.app.state.hub.sessions.get(pid)
        if session is not None and session.connection is not None:
            return session.connection
        assert time.monotonic() < deadline, "the page's connection was never attached"
        time.sleep(0.02)


def fresh_episode(page: RawPage) -> dict[str, Any]:
    """The first frames of an episode: a flood sent now stays within it."""
    return page.wait(lambda m: m["type"] == "frame" and m["step"] <= 3).message


def send_flood(page: RawPage, frame: dict[str, Any], prefix: str, n: int) -> list[str]:
    """``n`` feedback events on ``frame``, sent back to back; their ids."""
    ids = [f"{prefix}-{i}" for i in range(n)]
    t = time.time() * 1000.0
    page.send_all(
        [{"type": "feedback", "id": i, "value": 1, "t": t, "frame": frame["seq"]} for i in ids]
    )
    return ids


def answers_until(page: RawPage, ids: list[str], all_answered: bool) -> tuple[dict, Any]:
    """Every answer (ack or error) to ``ids`` by id, until all are answered or the socket
    closes; an id answered twice fails."""
    wanted, answers = set(ids), {}

    def record(message: dict[str, Any]) -> bool:
        key = message.get("id") if message["type"] == "ack" else message.get("ref")
        if message["type"] in ("ack", "error") and key in wanted:
            assert key not in answers, f"{key} answered twice"
            answers[key] = message
        return all_answered and len(answers) == len(wanted)

    return answers, page.wait(record)


def stored(flood: Flood, prefix: str) -> list[Any]:
    """The flooding participant's stored events of one flood."""
    _, _, _, events = run_rows(flood.server.db, flood.token)
    return [e for e in events if e.client_id.startswith(prefix + "-")]


def passed_at_most(rows: list[Any], rate: float, burst: int) -> float:
    """Events a full bucket lets through between the first and the last stored one."""
    received = [r.t_received for r in rows]
    return burst + rate * (max(received) - min(received)) + 1


def test_a_burst_beyond_60_events_is_refused_and_counted_the_interaction_limit_holding(flood):
    page = RawPage(flood.server.ws_url, flood.token)
    page.open()
    frame = fresh_episode(page)
    conn = server_connection(flood)
    ids = send_flood(page, frame, "burst", 100)
    answers, end = answers_until(page, ids, all_answered=True)
    assert end.close_code is None  # 40 refusals are within the abuse limit
    limited = [i for i in ids if answers[i].get("code") == "rate_limited"]
    rows = stored(flood, "burst")
    # Every event was answered once: taken by the episode (and stored), or refused here.
    assert sorted([r.client_id for r in rows] + limited) == sorted(ids)
    assert 60 <= len(rows) <= passed_at_most(rows, 30.0, 60)
    assert conn.rate_limited == len(limited) == 100 - len(rows)
    print(f"\nburst of {len(ids)}: {len(rows)} taken, {len(limited)} rate-limited")
    # The episode's interaction limit holds: 10 taken, the rest stored as refused.
    accepted = [r for r in rows if r.accepted]
    assert len(accepted) == LIMIT
    assert all("interaction limit" in r.reason for r in rows if not r.accepted)
    assert {answers[r.client_id]["type"] for r in accepted} == {"ack"}
    assert {answers[r.client_id]["code"] for r in rows if not r.accepted} == {"interaction_limit"}
    # At the episode's end its row counts them.
    page.wait(lambda m: m["type"] == "episode_end")
    page.wait(lambda m: m["type"] in ("countdown", "run_end"))
    _, episodes, _, _ = run_rows(flood.server.db, flood.token)
    (episode,) = [e for es in episodes.values() for e in es if e.id == rows[0].episode_id]
    assert (episode.feedback, episode.refused) == (LIMIT, len(rows) - LIMIT)
    assert episode.rate_limited == len(limited)  # the researcher sees the flood in the data
    page.close()


def test_a_flood_of_2000_events_is_cut_off_with_1008_and_every_event_read_is_answered(flood):
    other = flood.other.page
    seen_before, heard_before = max(other.paints), len(other.messages)
    page = RawPage(flood.server.ws_url, flood.token)
    page.open()
    frame = fresh_episode(page)
    conn = server_connection(flood)
    ids = send_flood(page, frame, "flood", 2000)
    answers, end = answers_until(page, ids, all_answered=False)
    assert (end.close_code, end.close_reason) == (1008, ABUSE)
    rows = stored(flood, "flood")
    limited = [i for i in ids if answers.get(i, {}).get("code") == "rate_limited"]
    read = len(rows) + conn.rate_limited
    # The server read a prefix of the flood and answered every event of it, then stopped.
    assert set(answers) == set(ids[:read]) and read < len(ids)
    assert sorted([r.client_id for r in rows] + limited) == sorted(ids[:read])
    assert conn.rate_limited == conn.refused == len(limited)
    assert 60 <= len(rows) <= passed_at_most(rows, 30.0, 60)
    assert conn.rate_limited >= 120 + 1  # the abuse limit, and the refusal that overflowed it
    print(f"\nflood of {len(ids)}: {read} read, {len(rows)} taken, {len(limited)} rate-limited")
    assert sum(r.accepted for r in rows) == LIMIT
    # The other participant trained on: new frames, its advice acknowledged, an episode done.
    flood.other.run(other.wait_paint(lambda p: p.seq > seen_before, timeout=60))
    flood.other.run(other.wait_type("ack", timeout=120, start=heard_before))
    start = len(other.messages)
    ended = flood.other.run(other.wait_type("episode_end", timeout=120, start=start))
    after = other.messages.index(ended) + 1
    flood.other.run(other.wait_type("countdown", timeout=60, start=after))
    runs, episodes, steps, _ = run_rows(flood.server.db, flood.other_token)
    (done,) = [e for e in episodes[runs[0].id] if e.number == ended["episode"]]
    assert [s.index for s in steps[done.id]] == list(range(done.steps)) and done.pauses == 0
