"""The server is killed with SIGKILL in the middle of three participants' runs and started again
on the same database: it is consistent, every acknowledged event is in it, no step is missing
in the middle of an episode, and the runs resume from their last checkpoints and complete."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx
from sqlalchemy import func, select

from server.db.engine import Database
from server.db.models import Checkpoint, Episode, Step
from server.live.sim_client import OracleBehaviour, SimulatedPage
from tests.database import ON_POSTGRES, database_arg, database_url
from tests.faults.conftest import acked, assert_steps_have_no_gap
from tests.server.conftest import add_study, fast_condition, join_training
from tests.server.test_live import run_rows

PARTICIPANTS = 3


def free_port() -> int:
    """A loopback port no one listens on now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def serve(db_path: Path, log: Path) -> tuple[subprocess.Popen[bytes], str]:
    """``python -m coachable serve`` on ``db_path`` with one worker; the process and its URL,
    once it answers."""
    port = free_port()
    env = {**os.environ, "COACHABLE_SEED_DEMO": "false", "COACHABLE_GRACE_PERIOD": "3"}
    command = [sys.executable, "-m", "coachable", "serve", "--port", str(port)]
    command += ["--db", database_arg(db_path), "--workers", "1"]
    with log.open("ab") as out:
        process = subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 180
    while True:
        if process.poll() is not None:
            raise RuntimeError(f"the server exited: {log.read_text()[-2000:]}")
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(f"{url}/api/health", timeout=5).status_code == 200:
                return process, url
        if time.monotonic() > deadline:
            process.kill()
            raise RuntimeError(f"the server did not start: {log.read_text()[-2000:]}")
        time.sleep(0.2)


def children(pid: int) -> set[int]:
    """The processes ``pid`` started (its workers)."""
    found = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        found |= {int(c) for c in (task / "children").read_text().split()}
    return found


def gone(pid: int) -> bool:
    """True once process ``pid`` has exited and been reaped (or is a zombie)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state == "Z"


def test_after_sigkill_the_data_is_whole_and_the_runs_resume(tmp_path):
    db_path, log = tmp_path / "coachable.db", tmp_path / "server.log"
    url = database_url(db_path)
    db = Database(url)
    add_study(db, "sigkill", fast_condition(episodes_per_run=3))
    process, base = serve(db_path, log)
    try:
        tokens = [join_training(base, "sigkill") for _ in range(PARTICIPANTS)]
        ws = base.replace("http", "ws") + "/ws/live"

        async def before():
            pages = [
                SimulatedPage(
                    ws,
                    token,
                    behaviour=OracleBehaviour("mountain_car", ("advice",), 0.3, seed=i),
                    seed=i,
                )
                for i, token in enumerate(tokens)
            ]
            for page in pages:
                await page.open()
            # Every run has its first episode's checkpoint and is in the middle of another.
            for page in pages:
                await page.wait_paint(lambda p: p.header["episode"] >= 2 and p.step >= 5, 90)
            workers = children(process.pid)
            os.kill(process.pid, signal.SIGKILL)
            cut = [acked(page) for page in pages]
            for page in pages:
                await page.close()
            return cut, workers

        acked_before, workers = asyncio.run(before())
        process.wait(30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(30)

    # The worker processes notice their server is gone and exit.
    deadline = time.monotonic() + 30
    while not all(gone(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert workers and all(gone(w) for w in workers)

    if not ON_POSTGRES:
        with contextlib.closing(sqlite3.connect(db_path)) as connection:
            assert connection.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
            assert connection.execute("PRAGMA foreign_key_check").fetchall() == []
    orphans = db.call(
        lambda s: s.scalar(
            select(func.count(Step.id)).where(~Step.episode_id.in_(select(Episode.id)))
        )
    )
    assert orphans == 0
    checkpoints, open_episodes = [], []
    for token, acked_ids in zip(tokens, acked_before, strict=True):
        runs, episodes, steps, events = run_rows(db, token)
        (run,) = runs
        # Every acknowledged event is stored: it was committed before its ack went out.
        assert acked_ids <= {e.client_id for e in events if e.accepted}
        assert_steps_have_no_gap(episodes, steps)
        # At most the episode that was cut is open (none if the kill fell in a countdown).
        cut = [e for e in episodes[run.id] if e.outcome is None]
        assert len(cut) <= 1 and all(e is episodes[run.id][-1] for e in cut)
        open_episodes.append(len(cut))
        checkpoints.append(
            db.call(
                lambda s, run_id=run.id: s.scalar(
                    select(Checkpoint.episodes_done)
                    .where(Checkpoint.run_id == run_id)
                    .order_by(Checkpoint.id.desc())
                )
            )
        )
    assert all(done >= 1 for done in checkpoints)

    process, base = serve(db_path, log)
    try:
        ws = base.replace("http", "ws") + "/ws/live"

        async def after():
            pages = [SimulatedPage(ws, token, seed=100 + i) for i, token in enumerate(tokens)]
            for page in pages:
                await page.open()
            starts = [await page.wait_type("run_start", timeout=60) for page in pages]
            for page in pages:
                await page.wait_type("training_end", timeout=120)
                await page.close()
            return starts

        starts = asyncio.run(after())
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(60)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(30)

    assert [s["episodes_done"] for s in starts] == checkpoints
    for token, acked_ids, cut in zip(tokens, acked_before, open_episodes, strict=True):
        runs, episodes, steps, events = run_rows(db, token)
        (run,) = runs
        assert run.status == "completed" and run.episodes_done == 3
        counted = [e.number for e in episodes[run.id] if e.counted]
        assert counted == [1, 2, 3]
        assert [e.outcome for e in episodes[run.id]].count("interrupted") == cut
        assert acked_ids <= {e.client_id for e in events if e.accepted}
        assert_steps_have_no_gap(episodes, steps)
    db.close()
