"""The heartbeat table: each process's row and its live sessions' rows, fresh or stale, and
what the dashboard makes of another process's rows (monitor, withdrawal, the relay's token)."""

from __future__ import annotations

import asyncio
import time

from fastapi.testclient import TestClient
from sqlalchemy import func, select

from coachable.cli import main
from server.admin.internal_token import TOKEN_TTL, sign, verify
from server.admin.live_relay import live_view_url
from server.admin.withdrawal import participant_by_code
from server.db.engine import Database
from server.db.models import LivePresence, LiveProcess, Participant
from server.live.presence import (
    PURGE_AFTER,
    Presence,
    ProcessInfo,
    beat,
    finite,
    internal_address,
    leave,
    sessions_elsewhere,
)
from server.settings import Settings
from tests.admin.conftest import form_csrf, log_in, make_app
from tests.admin.seed import seed_study
from tests.database import database_arg, database_url

A = ProcessInfo("a" * 16, "host-a", 101, "http://127.0.0.1:8001", 1000.0)
B = ProcessInfo("b" * 16, "host-b", 202, "http://127.0.0.1:8002", 1000.0)
STALE = 5.0


def figures(pid: int, step: int) -> dict:
    """Figures as ``session_figures`` makes them (the ones the monitor reads)."""
    return {
        "participant_id": pid,
        "code": f"P{pid}",
        "step": step,
        "episode_id": None,
        "frames": {"sent": step, "shown": step, "dropped": 0},
    }


def rows(db: Database) -> tuple[int, int]:
    """Process rows and session rows in the table."""
    return db.call(
        lambda s: (
            s.scalar(select(func.count()).select_from(LiveProcess)),
            s.scalar(select(func.count()).select_from(LivePresence)),
        )
    )


def test_a_heartbeat_publishes_the_sessions_and_sees_the_other_processes(tmp_path):
    db = Database(database_url(tmp_path / "p.db"))
    try:
        assert db.call(beat, A, {7: figures(7, 3), 8: figures(8, 0)}, 1000.0, STALE) == []
        seen = db.call(beat, B, {9: figures(9, 1)}, 1000.5, STALE)
        assert [(s.participant_id, s.figures["step"], s.process) for s in seen] == [
            (7, 3, A),
            (8, 0, A),
        ]
        # The next heartbeat replaces A's sessions: 8 ended, 7 went on.
        db.call(beat, A, {7: figures(7, 40)}, 1001.0, STALE)
        assert rows(db) == (2, 2)
        (seven,) = db.call(sessions_elsewhere, B.id, 1001.0 - STALE)
        assert (seven.participant_id, seven.figures["step"], seven.updated) == (7, 40, 1001.0)
        assert [s.process for s in db.call(sessions_elsewhere, A.id, 0.0, 9)] == [B]
        assert db.call(sessions_elsewhere, A.id, 0.0, 7) == []  # A's own
    finally:
        db.close()


def test_a_silent_process_is_ignored_once_stale_and_purged_later(tmp_path):
    db = Database(database_url(tmp_path / "p.db"))
    try:
        db.call(beat, A, {7: figures(7, 3)}, 1000.0, STALE)
        assert len(db.call(beat, B, {}, 1000.0 + STALE, STALE)) == 1  # exactly STALE: fresh
        assert db.call(beat, B, {}, 1000.1 + STALE, STALE) == []  # A was killed
        assert rows(db) == (2, 1)  # kept a while (its address names the process in the log)
        db.call(beat, B, {}, 1000.1 + PURGE_AFTER * STALE, STALE)
        assert rows(db) == (1, 0)
        # A process that hung that long and beats again announces itself again.
        db.call(beat, A, {7: figures(7, 4)}, 1001.0 + PURGE_AFTER * STALE, STALE)
        assert rows(db) == (2, 1)
        db.call(leave, A.id)  # a clean shutdown
        assert rows(db) == (1, 0)
    finally:
        db.close()


def test_figures_that_json_cannot_hold_are_stored_as_none(tmp_path):
    assert finite({"a": float("nan"), "b": [1.5, float("inf")], "c": "x"}) == {
        "a": None,
        "b": [1.5, None],
        "c": "x",
    }
    db = Database(database_url(tmp_path / "p.db"))
    try:
        db.call(beat, A, {7: {"drift_ppm": float("nan")}}, 1000.0, STALE)
        (seen,) = db.call(sessions_elsewhere, B.id, 0.0)
        assert seen.figures == {"drift_ppm": None}
    finally:
        db.close()


def test_the_internal_address_and_the_relay_url():
    assert internal_address(Settings(host="0.0.0.0", port=8003)) == "http://127.0.0.1:8003"
    assert internal_address(Settings(host="10.0.0.5", port=8001)) == "http://10.0.0.5:8001"
    settings = Settings(internal_url="https://node-2.lab:8443/")
    assert internal_address(settings) == "https://node-2.lab:8443"
    assert live_view_url(A, 7) == "ws://127.0.0.1:8001/ws/admin/live/7"
    secure = ProcessInfo("c" * 16, "h", 1, "https://node-2.lab:8443", 0.0)
    assert live_view_url(secure, 7) == "wss://node-2.lab:8443/ws/admin/live/7"


def test_an_internal_token_opens_one_participant_on_one_process_for_a_short_time():
    secret = "s" * 40
    now = 1_000_000.0
    token = sign(secret, A.id, 7, now)
    assert verify(secret, token, A.id, 7, now)
    assert verify(secret, token, A.id, 7, now + TOKEN_TTL - 1)
    assert not verify(secret, token, A.id, 7, now + TOKEN_TTL + 1)  # expired
    assert not verify(secret, token, B.id, 7, now)  # another process
    assert not verify(secret, token, A.id, 8, now)  # another participant
    assert not verify("t" * 40, token, A.id, 7, now)  # another secret
    assert not verify(None, token, A.id, 7, now)  # no secret here: no relay at all
    expires, mac = token.split(".")
    assert not verify(secret, f"{int(expires) + 60}.{mac}", A.id, 7, now)  # a later expiry
    assert not verify(secret, f"{expires}.{mac[:-1]}0", A.id, 7, now)
    assert not verify(secret, "", A.id, 7, now) and not verify(secret, None, A.id, 7, now)
    assert not verify(secret, f"{int(now) + 10_000}.{mac}", A.id, 7, now)  # too far ahead


def test_a_participant_another_live_process_trains_is_not_withdrawn(tmp_path):
    app = make_app(tmp_path / "coachable.db")
    db = app.state.db
    try:
        seed_study(db)
        code = "RESU0000"  # the first participant seed_study makes
        pid = db.call(participant_by_code, "results", code)
        client = TestClient(app)
        assert log_in(client).status_code == 303
        csrf = {"X-CSRF-Token": form_csrf(client.get("/admin").text)}
        now = app.state.clock.now()
        db.call(beat, A, {pid: figures(pid, 3)}, now, STALE)
        withdraw = f"/admin/participants/{pid}/withdraw"
        refused = client.post(withdraw, data={"code": code}, headers=csrf, follow_redirects=False)
        assert refused.status_code == 409, refused.text
        assert "training right now" in refused.text
        # A was killed: once its heartbeat is stale the participant can be withdrawn.
        db.call(beat, A, {pid: figures(pid, 3)}, now - STALE - 1, STALE)
        done = client.post(withdraw, data={"code": code}, headers=csrf, follow_redirects=False)
        assert done.status_code == 303, done.text
        assert db.call(lambda s: s.get(Participant, pid)) is None
    finally:
        db.close()


def test_the_monitor_lists_another_processs_sessions_naming_it_until_it_goes_stale(tmp_path):
    app = make_app(tmp_path / "coachable.db", presence_interval_s=0.2, presence_stale_s=2.0)
    db = app.state.db
    with TestClient(app) as client:
        presence = app.state.presence
        assert log_in(client).status_code == 303
        (me,) = db.call(lambda s: list(s.scalars(select(LiveProcess))))
        assert (me.id, me.pid, me.address) == (
            presence.me.id,
            presence.me.pid,
            "http://127.0.0.1:8000",
        )
        now = app.state.clock.now()
        db.call(beat, A, {41: figures(41, 12)}, now, 2.0)
        (row,) = client.get("/api/admin/live").json()["participants"]
        assert (row["participant_id"], row["step"], row["process"]["id"]) == (41, 12, A.id)
        assert row["process"]["name"] == "127.0.0.1:8001 (host-a, pid 101)"
        assert row["links"]["live"] == "/admin/live/41"
        # The heartbeat task reads it too, for the live view's relay.
        deadline = time.monotonic() + 10
        while presence.holder(41) is None:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert presence.holder(41).process == A
        db.call(beat, A, {41: figures(41, 12)}, now - 2.5, 2.0)  # silent for 2.5 s
        assert client.get("/api/admin/live").json()["participants"] == []
        while presence.holder(41) is not None:  # at the next heartbeat
            assert time.monotonic() < deadline
            time.sleep(0.05)
    # A clean shutdown deletes this process's row; A's stays until purged.
    assert [p.id for p in db.call(lambda s: list(s.scalars(select(LiveProcess))))] == [A.id]
    db.close()


def test_the_withdraw_command_refuses_a_participant_a_live_process_trains(tmp_path, capsys):
    path = tmp_path / "coachable.db"
    db = Database(database_url(path))
    try:
        seed_study(db)
        pid = db.call(participant_by_code, "results", "RESU0001")
        db.call(beat, A, {pid: figures(pid, 3)}, time.time(), STALE)
        assert main(["withdraw", "results", "RESU0001", "--db", database_arg(path)]) != 0
        assert "training right now on server process 127.0.0.1:8001" in capsys.readouterr().err
        assert db.call(lambda s: s.get(Participant, pid)) is not None
        db.call(leave, A.id)
        assert main(["withdraw", "results", "RESU0001", "--db", database_arg(path)]) == 0
        assert db.call(lambda s: s.get(Participant, pid)) is None
    finally:
        db.close()


def test_a_process_alone_publishes_whom_it_holds_and_its_figures_once_another_is_live(tmp_path):
    db = Database(database_url(tmp_path / "p.db"))
    computed = []
    clock = [1000.0]

    def local() -> dict:
        computed.append(clock[0])
        return {7: figures(7, 3)}

    presence = Presence(db, A, local, lambda: clock[0], 1.0, STALE, holding=lambda: [7])

    def published() -> dict:
        return db.call(
            lambda s: {p.participant_id: p.figures for p in s.scalars(select(LivePresence))}
        )

    try:
        asyncio.run(presence.beat_once())
        # Alone: the participant is published (the withdrawal's check sees it), no figures.
        assert published() == {7: {}} and computed == []
        assert [s.participant_id for s in db.call(sessions_elsewhere, B.id, 0.0)] == [7]
        clock[0] = 1001.0
        db.call(beat, B, {}, 1001.0, STALE)  # another process starts
        asyncio.run(presence.beat_once())  # sees it: publishes the figures from the next beat
        clock[0] = 1002.0
        asyncio.run(presence.beat_once())
        assert published() == {7: figures(7, 3)} and computed == [1002.0]
        clock[0] = 1002.0 + STALE + 1  # B went silent: alone again after the next beat
        asyncio.run(presence.beat_once())
        asyncio.run(presence.beat_once())
        assert published() == {7: {}}
    finally:
        db.close()
