"""The database busy, locked or failing: a clear error, a retry where it is safe, nothing lost."""

from __future__ import annotations

import asyncio
import logging
import sqlite3

import pytest
from sqlalchemy import text
from sqlalchemy.exc import OperationalError

from server.db.engine import Database, StorageError, backoff
from server.live import store, writer
from server.live.sim_client import SimulatedPage
from tests.faults.conftest import (
    BUSY_TIMEOUT,
    DatabaseLock,
    acked,
    answer,
    assert_steps_have_no_gap,
    new_participant,
)
from tests.server.test_live import run_rows


def probe_database(tmp_path, **kwargs) -> tuple[Database, object]:
    """A SQLite file with one table, opened as the server opens its database."""
    path = tmp_path / "probe.db"
    with sqlite3.connect(path) as connection:
        connection.execute("CREATE TABLE probe (n INTEGER)")
    return Database(f"sqlite:///{path}", **kwargs), path


def disk_full() -> OperationalError:
    """The error SQLite raises when the disk is full."""
    return OperationalError("INSERT", {}, sqlite3.OperationalError("database or disk is full"))


async def until(condition, timeout: float = 30.0) -> None:
    """Wait until ``condition()`` holds (checked every 20 ms, ``timeout`` seconds at most)."""
    async with asyncio.timeout(timeout):
        while not condition():
            await asyncio.sleep(0.02)


def test_the_backoff_doubles_up_to_its_cap():
    assert backoff(0) == []
    assert backoff(3) == [0.05, 0.1, 0.2]
    assert backoff(7) == [0.05, 0.1, 0.2, 0.4, 0.8, 1.0, 1.0]


@pytest.mark.sqlite_only
def test_a_write_locked_out_by_another_process_is_retried_and_commits(tmp_path):
    db, path = probe_database(tmp_path, busy_timeout=0.1, retries=2)
    lock = DatabaseLock(path)
    attempts = []

    def insert(session):
        attempts.append(len(attempts) + 1)
        if len(attempts) == 2:
            lock.release()  # the other process commits while the first attempt waits to retry
        session.execute(text("INSERT INTO probe (n) VALUES (7)"))

    try:
        asyncio.run(db.run(insert))
        assert db.call(lambda s: s.scalar(text("SELECT group_concat(n) FROM probe"))) == "7"
    finally:
        lock.release()
        db.close()
    assert attempts == [1, 2]  # the first was rolled back whole; the retry wrote the row once


@pytest.mark.sqlite_only
def test_a_lock_held_past_every_retry_is_a_clear_storage_busy_error(tmp_path):
    db, path = probe_database(tmp_path, busy_timeout=0.1, retries=2)
    lock = DatabaseLock(path)
    attempts = []

    def insert(session):
        attempts.append(1)
        session.execute(text("INSERT INTO probe (n) VALUES (1)"))

    try:
        with pytest.raises(StorageError) as refused:
            asyncio.run(db.run(insert))
    finally:
        lock.release()
    try:
        assert refused.value.code == "storage_busy"
        assert "database is locked" in refused.value.message
        assert len(attempts) == 3  # one attempt and the two retries
        assert db.call(lambda s: s.scalar(text("SELECT count(*) FROM probe"))) == 0
    finally:
        db.close()


def test_a_failed_write_is_not_retried_blindly_and_says_why(tmp_path):
    db, _ = probe_database(tmp_path, busy_timeout=0.1, retries=2)
    attempts = []

    def insert(session):
        attempts.append(1)
        raise disk_full()

    try:
        with pytest.raises(StorageError) as refused:
            asyncio.run(db.run(insert))
    finally:
        db.close()
    assert refused.value.code == "storage_failed"
    assert "disk is full" in refused.value.message
    assert len(attempts) == 1


@pytest.mark.sqlite_only
def test_a_locked_database_delays_acks_and_loses_no_step(fault_server, caplog):
    caplog.set_level(logging.WARNING)
    # 100 ms steps: the episode (200 steps) outlasts the lock and the steps after it.
    token = new_participant(fault_server, "locked", step_wait_ms=100, episodes_per_run=1)
    path = fault_server.app.state.settings.db_path
    steps_writer = fault_server.app.state.hub.writer

    async def scenario():
        page = SimulatedPage(fault_server.ws_url, token)
        await page.open()
        await page.wait_paint(lambda p: p.step >= 5)
        before = page.press("advice", action=2)
        assert (await answer(page, before.id))["type"] == "ack"
        lock = await asyncio.to_thread(DatabaseLock, path)
        try:
            locked_at = page.on_screen.step
            start = len(page.messages)
            during = page.press("advice", action=2)
            busy = await answer(page, during.id, start)
            # The steps go on while nothing can be written; the writer keeps their rows.
            await page.wait_paint(lambda p: p.step >= locked_at + 15)
            await until(lambda: steps_writer.failures > 0)
            queued_while_locked = steps_writer.queued
            unacked_while_locked = during.id not in acked(page)
        finally:
            await asyncio.to_thread(lock.release)
        ack = await page.wait_for(lambda m: m.get("type") == "ack" and m["id"] == during.id)
        page.send({"type": "finish", "t": page.browser_time() * 1000})
        await page.wait_type("training_end", timeout=60)
        await page.close()
        return before, during, busy, ack, unacked_while_locked, locked_at, queued_while_locked

    before, during, busy, ack, unacked_while_locked, locked_at, queued = asyncio.run(scenario())
    assert queued > 0 and steps_writer.queued == 0
    assert busy["type"] == "error" and busy["code"] == "storage_busy"
    assert "database is locked" in busy["message"] and "acknowledged once" in busy["message"]
    assert unacked_while_locked and ack["kind"] == "advice"
    runs, episodes, steps, events = run_rows(fault_server.db, token)
    assert [(e.client_id, e.accepted) for e in events] == [(before.id, True), (during.id, True)]
    assert_steps_have_no_gap(episodes, steps)
    (episode,) = episodes[runs[0].id]
    assert episode.steps >= locked_at + 15  # the steps of the locked time are stored
    logged = [r.getMessage() for r in caplog.records]
    assert any("step rows failed" in m and "retried" in m for m in logged)
    assert any("step rows written again" in m for m in logged)
    assert any(during.id in m and "not stored yet" in m for m in logged)


def test_a_failing_write_is_reported_retried_and_nothing_is_dropped(
    fault_server, monkeypatch, caplog
):
    caplog.set_level(logging.WARNING)
    token = new_participant(fault_server, "disk-full", episodes_per_run=1)
    failures = {"events": 2, "steps": 2}

    def failing(name, real):
        def fn(session, *args):
            if failures[name] > 0:
                failures[name] -= 1
                raise disk_full()
            return real(session, *args)

        return fn

    async def scenario():
        page = SimulatedPage(fault_server.ws_url, token)
        await page.open()
        await page.wait_paint(lambda p: p.step >= 5)
        monkeypatch.setattr(store, "add_interaction", failing("events", store.add_interaction))
        monkeypatch.setattr(writer, "_write", failing("steps", writer._write))
        press = page.press("advice", action=2)
        refused = await answer(page, press.id)
        ack = await page.wait_for(lambda m: m.get("type") == "ack" and m["id"] == press.id)
        await page.wait_paint(lambda p: p.step >= 30)
        page.send({"type": "finish", "t": page.browser_time() * 1000})
        await page.wait_type("training_end", timeout=60)
        await page.close()
        return press, refused, ack

    press, refused, ack = asyncio.run(scenario())
    assert refused["type"] == "error" and refused["code"] == "storage_failed"
    assert "disk is full" in refused["message"]
    assert ack["id"] == press.id
    assert failures == {"events": 0, "steps": 0}
    runs, episodes, steps, events = run_rows(fault_server.db, token)
    assert [(e.client_id, e.accepted) for e in events] == [(press.id, True)]
    assert_steps_have_no_gap(episodes, steps)
    (episode,) = episodes[runs[0].id]
    assert episode.outcome == "finished" and episode.steps >= 30
    logged = [(r.levelno, r.getMessage()) for r in caplog.records]
    assert any(lvl == logging.ERROR and "disk is full" in m and press.id in m for lvl, m in logged)
    assert any(lvl == logging.ERROR and "step rows failed" in m for lvl, m in logged)


@pytest.mark.sqlite_only
def test_the_busy_timeout_setting_reaches_sqlite(fault_server):
    with fault_server.db.engine.connect() as connection:
        timeout = connection.exec_driver_sql("PRAGMA busy_timeout").scalar()
    assert timeout == round(BUSY_TIMEOUT * 1000)
