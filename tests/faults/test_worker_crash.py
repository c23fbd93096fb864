"""A worker process crashes: only its participant's session ends, with a clear message; the run
resumes from its last checkpoint on reload, and the other participant trains on undisturbed."""

from __future__ import annotations

import asyncio
import os
import signal

from server.live.sim_client import OracleBehaviour, SimulatedPage
from tests.faults.conftest import assert_steps_have_no_gap
from tests.server.conftest import add_study, fast_condition, join_training
from tests.server.test_live import run_rows


def longest_gap(page: SimulatedPage, after: float | None, before: float | None) -> float:
    """The longest time between two frames the page painted in (after, before), seconds."""
    paints = sorted(
        p.t
        for p in page.paints.values()
        if (after is None or p.t >= after) and (before is None or p.t < before)
    )
    return max(later - earlier for earlier, later in zip(paints, paints[1:], strict=False))


def test_a_crashed_worker_ends_only_its_session(fault_server):
    add_study(fault_server.db, "crash", fast_condition(episodes_per_run=2))
    token_a, token_b = (
        join_training(fault_server.url, "crash"),
        join_training(fault_server.url, "crash"),
    )
    pool = fault_server.app.state.hub.pool

    def session_of(code):
        return next(
            s for s in fault_server.app.state.hub.sessions.values() if s.participant.code == code
        )

    async def scenario():
        a = SimulatedPage(fault_server.ws_url, token_a, seed=1)
        b = SimulatedPage(
            fault_server.ws_url,
            token_b,
            behaviour=OracleBehaviour("mountain_car", ("advice",), 0.2, seed=2),
            seed=2,
        )
        await a.open()
        await b.open()
        code_a = (await a.wait_type("welcome"))["participant"]
        code_b = (await b.wait_type("welcome"))["participant"]
        # A is in its second episode: the first one's checkpoint is stored.
        await a.wait_paint(lambda p: p.header["episode"] == 2 and p.step >= 5, 60)
        await b.wait_paint(lambda p: p.step >= 5, 60)
        worker_a, worker_b = (
            pool.worker_of(session_of(code_a).key),
            pool.worker_of(session_of(code_b).key),
        )
        assert worker_a is not worker_b  # one session per worker, the least busy first
        killed = worker_a.pid
        b_seq = max(b.paints)
        os.kill(killed, signal.SIGKILL)
        killed_at = b.browser_time()
        failed = await a.wait_type("error", timeout=30)
        runs, episodes, _, _ = run_rows(fault_server.db, token_a)
        marked = runs[0].status, [e.outcome for e in episodes[runs[0].id]]
        # B's frames keep coming while A's failure is handled.
        await b.wait_paint(lambda p: p.seq >= b_seq + 20, 30)
        await a.close()

        # A reloads: the run resumes from the checkpoint on a live worker.
        again = SimulatedPage(fault_server.ws_url, token_a, seed=3)
        await again.open()
        start = await again.wait_type("run_start")
        replacement = pool.worker_of(session_of(code_a).key)
        await again.wait_type("training_end", timeout=90)
        await b.wait_type("training_end", timeout=90)
        await again.close()
        await b.close()
        async with asyncio.timeout(90):  # the replacement imports torch: seconds on a busy machine
            while not all(w.alive for w in pool.workers):
                await asyncio.sleep(0.1)
        return failed, marked, start, killed, replacement, b, killed_at

    failed, marked, start, killed, replacement, b, killed_at = asyncio.run(scenario())
    print(
        "B's longest gap between painted frames: "
        f"{longest_gap(b, None, killed_at) * 1000:.0f} ms before A's worker was killed, "
        f"{longest_gap(b, killed_at, None) * 1000:.0f} ms after"
    )
    assert failed["code"] == "worker_failed"
    # A's run is not left running: it waits, interrupted, for the page to come back.
    status, outcomes = marked
    assert status == "interrupted" and outcomes[1:] == ["interrupted"]
    assert "stopped unexpectedly" in failed["message"] and "reload" in failed["message"]
    assert all(m["type"] != "error" for m in b.messages)
    assert start["episodes_done"] == 1
    assert replacement.alive and replacement.pid != killed
    assert all(w.alive for w in pool.workers) and killed not in pool.pids
    assert pool.replaced >= 1

    runs_a, episodes_a, steps_a, _ = run_rows(fault_server.db, token_a)
    (run_a,) = runs_a
    assert [
        (e.index, e.number, e.outcome == "interrupted", e.counted) for e in episodes_a[run_a.id]
    ] == [
        (0, 1, False, True),
        (1, 2, True, False),
        (2, 2, False, True),
    ]
    assert run_a.status == "completed" and run_a.episodes_done == 2
    assert_steps_have_no_gap(episodes_a, steps_a)

    runs_b, episodes_b, steps_b, events_b = run_rows(fault_server.db, token_b)
    (run_b,) = runs_b
    assert run_b.status == "completed" and [e.number for e in episodes_b[run_b.id]] == [1, 2]
    assert all(e.pauses == 0 for e in episodes_b[run_b.id])
    assert_steps_have_no_gap(episodes_b, steps_b)
    assert {m["id"] for m in b.messages if m["type"] == "ack"} == {
        e.client_id for e in events_b if e.accepted
    }
