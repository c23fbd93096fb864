"""A server restart in the middle of a run: the run resumes from its last checkpoint."""

from __future__ import annotations

import asyncio

from sqlalchemy import select

from agents.agent import FusionAgent
from server.db.models import Checkpoint
from server.live.sim_client import OracleBehaviour, SimulatedPage
from tests.server.conftest import add_study, fast_condition, join_training, start_server
from tests.server.test_live import run_rows


def test_after_a_restart_the_run_resumes_from_its_last_checkpoint(tmp_path):
    db_path = tmp_path / "coachable.db"
    first = start_server(db_path)
    try:
        add_study(first.db, "restart", fast_condition(episodes_per_run=3))
        token = join_training(first.url, "restart")

        async def before():
            page = SimulatedPage(
                first.ws_url, token, behaviour=OracleBehaviour("mountain_car", ("advice",), 0.2)
            )
            await page.open()
            await page.wait_paint(lambda p: p.header["episode"] == 2 and p.step >= 10, 60)
            await asyncio.sleep(0.3)  # acknowledgements in flight arrive
            await page.close()
            return {m["id"] for m in page.messages if m["type"] == "ack"}

        acked_before = asyncio.run(before())
    finally:
        first.stop()  # the run is cut in the middle of episode 2

    second = start_server(db_path)
    try:

        async def after():
            page = SimulatedPage(second.ws_url, token)
            await page.open()
            start = await page.wait_type("run_start")
            await page.wait_type("training_end", timeout=60)
            await page.close()
            return start

        start = asyncio.run(after())
        runs, episodes, steps, events = run_rows(second.db, token)
        with second.db.sessions() as session:
            final = session.scalar(
                select(Checkpoint.agent).where(
                    Checkpoint.run_id == runs[0].id, Checkpoint.kind == "run"
                )
            )
    finally:
        second.stop()

    assert start["episodes_done"] == 1
    assert [
        (e.index, e.number, e.outcome == "interrupted", e.counted) for e in episodes[runs[0].id]
    ] == [(0, 1, False, True), (1, 2, True, False), (2, 2, False, True), (3, 3, False, True)]
    assert runs[0].status == "completed" and runs[0].episodes_done == 3
    # The resumed agent is the checkpointed one: it has seen episode 1 and the two after it.
    assert FusionAgent.load(final).episodes == 3
    # Every event acknowledged before the restart is stored; the cut episode's steps are kept.
    assert acked_before <= {e.client_id for e in events if e.accepted}
    interrupted = episodes[runs[0].id][1]
    assert [s.index for s in steps[interrupted.id]] == list(range(len(steps[interrupted.id])))
    assert len(steps[interrupted.id]) >= 10
