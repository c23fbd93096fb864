"""A server restart in the middle of a run: the run resumes from its last checkpoint, and
nothing executed before the stop is lost on the way down."""

from __future__ import annotations

import asyncio
import contextlib
import threading

import pytest
from sqlalchemy import select

from agents.agent import FusionAgent
from server.db.engine import Database
from server.db.models import Checkpoint, Step, Study, TrainingRun
from server.live import store
from server.live.sim_client import OracleBehaviour, SimulatedPage
from server.live.writer import StepWriter
from server.participants.service import create_participant
from tests.database import database_url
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
            painted = {p.step for p in page.paints.values() if p.header["episode"] == 2}
            return {m["id"] for m in page.messages if m["type"] == "ack"}, painted

        acked_before, painted = asyncio.run(before())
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
    stored = [s.index for s in steps[interrupted.id]]
    assert stored == list(range(len(stored)))
    # Every step painted was executed and stored, except perhaps the one left on screen.
    assert painted - set(stored) <= {max(painted)} and len(stored) >= 10


def step_row(episode_id: int, index: int) -> dict:
    """A step row as a session queues it."""
    t = 100.0 + index * 0.05
    return {
        "episode_id": episode_id,
        "index": index,
        "observation": [-0.5, 0.0],
        "planned": 2,
        "executed": 2,
        "reward": -1.0,
        "terminated": False,
        "truncated": False,
        "weights": {},
        "frame_seq": index + 1,
        "t_planned": t,
        "t_due": t,
        "t_sent": t,
        "t_shown": None,
        "t_shown_browser": None,
        "t_executed": t,
    }


def an_episode(session) -> int:
    """A run with one episode for a new participant of the study ``writer``; its id."""
    study = session.scalar(select(Study).where(Study.slug == "writer"))
    participant, _ = create_participant(session, study)
    run = TrainingRun(
        participant_id=participant.id,
        condition_id=study.conditions[0].id,
        kind="training",
        number=1,
        seed=0,
        config={},
    )
    session.add(run)
    session.flush()
    return store.start_episode(session, run.id, 0, 1, 0, 0.0)


@pytest.mark.parametrize("stop", ["session cancelled in its flush", "writer closed"])
def test_a_flush_cut_short_by_the_stop_still_writes_its_rows(tmp_path, stop):
    # The database thread is busy (another session's commit) when the server stops, so the
    # steps' write waits in its queue: a cancelled wait used to drop the rows taken out.
    db = Database(database_url(tmp_path / "coachable.db"))
    add_study(db, "writer", fast_condition())
    episode = db.call(an_episode)

    async def scenario():
        writer = StepWriter(db, interval=0.05 if stop == "writer closed" else 60.0)
        writer.start()
        release = threading.Event()
        busy = asyncio.ensure_future(db.run(lambda session: release.wait(10)))
        for index in range(12):
            writer.add(step_row(episode, index))
        if stop == "writer closed":
            while writer.queued:  # the writer's own batch is taken and waits for the thread
                await asyncio.sleep(0.01)
            closing = asyncio.create_task(writer.close())
        else:
            flushing = asyncio.create_task(writer.flush())  # an episode's end
            await asyncio.sleep(0.05)
            flushing.cancel()  # the session is stopped in the middle of it
            closing = asyncio.create_task(writer.close())
        await asyncio.sleep(0.05)
        release.set()
        await busy
        await closing
        if stop != "writer closed":
            with contextlib.suppress(asyncio.CancelledError):
                await flushing
        return writer

    try:
        writer = asyncio.run(scenario())
        stored = db.call(
            lambda s: list(
                s.scalars(select(Step.index).where(Step.episode_id == episode).order_by(Step.index))
            )
        )
    finally:
        db.close()
    assert stored == list(range(12))
    assert (writer.rows_written, writer.queued, writer.failures) == (12, 0, 0)
