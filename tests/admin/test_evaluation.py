"""The evaluation of each training run's learned model: queued when the run ends, played by the
worker process in the background, with progress, failures and restarts in the database."""

from __future__ import annotations

import asyncio
import os
import secrets
import signal
import time

import pytest
from sqlalchemy import select

from agents.agent import FusionAgent
from agents.episode import Episode, run_episode
from agents.evaluation import evaluate
from agents.registry import make_agent
from coachable.cli import main
from envs import make_env
from envs.teachers import make_oracle
from envs.teachers.oracle_teacher import make_teacher
from server.db.engine import Database
from server.db.models import Evaluation, Participant, TrainingRun
from server.evaluation.queue import FIRST_SEED, retry_failed, study_progress
from server.evaluation.worker import EvaluationWorker, run_pending
from server.live.sim_client import SimulatedPage
from server.live.store import end_run, save_checkpoint
from server.participants.service import token_hash
from server.studies.service import create_study, get_study
from server.studies.spec import ConditionSpec, EvaluationSpec, StudySpec
from tests.admin.conftest import make_app
from tests.database import database_arg
from tests.server.conftest import fast_condition, join_training, start_server

WAIT = 120.0
"""Seconds a test waits for the worker (a loaded machine is slow to spawn it)."""


def grid(name: str, algorithm: str, env: str = "gridworld") -> ConditionSpec:
    """A condition learning from advice, by default on the gridworld (its episodes are short)."""
    return ConditionSpec(
        name=name,
        env=env,
        algorithm=algorithm,
        interaction="advice",
        familiarization=False,
        countdown_s=0.1,
    )


def add_study(db, slug: str, *conditions: ConditionSpec, episodes: int = 5, model: str = "q"):
    """A study whose runs are evaluated for ``episodes`` episodes of ``model``."""
    spec = StudySpec(
        slug=slug,
        name=slug,
        condition_order="fixed",
        evaluation=EvaluationSpec(episodes=episodes, model=model),
        conditions=list(conditions),
    )
    db.call(create_study, spec)


def ended_run(db, slug: str, agent: bytes, position: int = 0, kind: str = "training", end="run"):
    """A participant's run of a condition, closed as the live session closes one: the agent
    saved as a checkpoint of kind ``end`` (None: none), then ``end_run``; returns the run id."""

    def make(session):
        study = get_study(session, slug)
        participant = Participant(
            study_id=study.id,
            token_hash=token_hash(secrets.token_urlsafe(16)),
            code=secrets.token_hex(4).upper(),
            condition_order=list(range(len(study.conditions))),
        )
        session.add(participant)
        session.flush()
        run = TrainingRun(
            participant_id=participant.id,
            condition_id=study.conditions[position].id,
            kind=kind,
            number=1,
            seed=1,
            config={},
        )
        session.add(run)
        session.flush()
        if end is not None:
            save_checkpoint(session, run.id, end, 1, 1, agent)
        end_run(session, run.id, "completed", {"episodes_done": 1})
        return run.id

    return db.call(make)


def evaluations(db, run_id: int) -> list[Evaluation]:
    """The run's evaluation rows."""
    return list(
        db.call(lambda s: s.scalars(select(Evaluation).where(Evaluation.run_id == run_id)).all())
    )


def evaluation(db, run_id: int) -> Evaluation:
    """The run's one evaluation row."""
    (row,) = evaluations(db, run_id)
    return row


def trained_sim_advice() -> bytes:
    """Simultaneous Advice on the gridworld after three episodes with the oracle's advice: its
    fused policy follows the advice model, its Q alone has learned little."""
    env = make_env("gridworld")
    agent = make_agent("sim_advice", env, seed=1)
    teacher = make_teacher(make_oracle("gridworld"), "advice", probability=0.5, seed=1)
    for seed in range(3):
        run_episode(Episode(env, agent, kinds=("advice",)), teacher, step_wait=0.1, seed=seed)
    return agent.save()


def untrained(algorithm: str, env: str) -> bytes:
    """A fresh agent's checkpoint."""
    return make_agent(algorithm, env, seed=1).save()


def direct(agent: bytes, env: str, episodes: int, model: str) -> list[float]:
    """The returns of ``agents.evaluation.evaluate`` with the worker's seeds."""
    played = evaluate(
        FusionAgent.load(agent), make_env(env), episodes=episodes, seed=FIRST_SEED, model=model
    )
    return played.returns


async def until(predicate, timeout: float = WAIT, what: str = "the worker") -> None:
    """Wait (yielding to the worker's task) until ``predicate()`` holds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not get there within {timeout} s")
        await asyncio.sleep(0.05)


def test_a_training_run_that_ends_queues_its_evaluation(app):
    db = app.state.db
    add_study(db, "queue", grid("Advice", "advice"), grid("Sim Advice", "sim_advice"))
    agent = untrained("advice", "gridworld")
    advice = evaluation(db, ended_run(db, "queue", agent, position=0))
    assert (advice.status, advice.episodes, advice.returns, advice.successes) == (
        "pending",
        5,
        [],
        [],
    )
    assert advice.model == "fused", "Advice has no reward model: its fused policy is evaluated"
    sim = evaluation(db, ended_run(db, "queue", untrained("sim_advice", "gridworld"), 1))
    assert sim.model == "q"
    assert evaluations(db, ended_run(db, "queue", agent, kind="familiarization")) == []
    assert evaluations(db, ended_run(db, "queue", agent, end="episode")) == [], "no end: none"
    assert evaluations(db, ended_run(db, "queue", agent, end=None)) == []
    db.call(end_run, advice.run_id, "completed", {})  # closed again: still one evaluation
    assert len(evaluations(db, advice.run_id)) == 1
    add_study(db, "no-evaluation", grid("Advice", "advice"), episodes=0)
    assert evaluations(db, ended_run(db, "no-evaluation", agent)) == []
    study = db.call(get_study, "queue")
    progress = db.call(study_progress, study.id)
    assert (progress["pending"], progress["done"], progress["episodes_total"]) == (2, 0, 10)


def test_the_worker_restarts_stale_runs_survives_a_killed_process_and_plays_each_model(app):
    db = app.state.db
    # 400 Mountain Car episodes of 200 steps: still running when its process is killed.
    car = untrained("advice", "mountain_car")
    add_study(db, "long", grid("Advice", "advice", env="mountain_car"), episodes=400)
    long_run = ended_run(db, "long", car)
    agent = trained_sim_advice()
    add_study(db, "model-q", grid("Sim Advice", "sim_advice"), episodes=12, model="q")
    add_study(db, "model-fused", grid("Sim Advice", "sim_advice"), episodes=12, model="fused")
    q_run, fused_run = ended_run(db, "model-q", agent), ended_run(db, "model-fused", agent)
    long_study = db.call(get_study, "long")

    def crash_left_running(session):
        row = session.scalar(select(Evaluation).where(Evaluation.run_id == q_run))
        row.status, row.returns, row.successes = "running", [999.0], [None]

    db.call(crash_left_running)

    async def scenario():
        worker = EvaluationWorker(db, poll_interval=0.05, every=2)
        await worker.start()
        # The task has not run yet: what start() left is the restart's doing alone.
        stale = evaluation(db, q_run)
        assert (stale.status, stale.returns) == ("pending", [])
        try:
            await until(lambda: len(evaluation(db, long_run).returns) >= 2, what="progress")
            running = evaluation(db, long_run)
            assert running.status == "running" and len(running.returns) % 2 == 0
            progress = db.call(study_progress, long_study.id)
            assert progress["running"] == 1 and progress["episodes_done"] >= 2
            assert progress["episodes_total"] == 400
            os.kill(worker.process.pid, signal.SIGKILL)
            await until(lambda: all(evaluation(db, r).status == "done" for r in (q_run, fused_run)))
        finally:
            await worker.close()

    asyncio.run(scenario())
    failed = evaluation(db, long_run)
    assert failed.status == "failed"
    assert "evaluation process stopped" in failed.error and "SIGKILL" in failed.error
    assert 2 <= len(failed.returns) < 400, "the episodes played before the crash are kept"
    assert failed.returns == direct(car, "mountain_car", len(failed.returns), "fused")
    assert db.call(retry_failed, long_study.id) == 1
    again = evaluation(db, long_run)
    assert (again.status, again.returns, again.error) == ("pending", [], None)
    # A fresh process played the rest, each with the model its study asked for.
    q, fused = evaluation(db, q_run), evaluation(db, fused_run)
    assert q.returns == direct(agent, "gridworld", 12, "q")
    assert fused.returns == direct(agent, "gridworld", 12, "fused")
    assert q.returns != fused.returns, "the two models play differently"
    assert q.successes == [None] * 12, "the gridworld does not tell success"
    assert q.finished_at is not None and q.error is None


def test_progress_is_written_while_the_evaluation_plays(app):
    db = app.state.db
    add_study(db, "progress", grid("Advice", "advice"), episodes=7)
    agent = untrained("advice", "gridworld")
    run_id = ended_run(db, "progress", agent)
    seen = []

    def on_episodes(job, n):
        seen.append((n, len(evaluation(db, job.run_id).returns)))

    assert run_pending(db, every=2, on_episodes=on_episodes) == {"done": 1, "failed": 0}
    # After episodes 1..6 the row holds what the last write of every second episode left.
    assert [stored for _, stored in seen[:6]] == [0, 2, 2, 4, 4, 6]
    assert sum(n for n, _ in seen) == 7
    done = evaluation(db, run_id)
    assert done.status == "done" and done.returns == direct(agent, "gridworld", 7, "fused")


def test_evaluate_command_plays_what_a_stopped_server_left(tmp_path, capsys):
    path = tmp_path / "evaluate.db"
    app = make_app(path)
    db = app.state.db
    add_study(db, "offline", grid("Advice", "advice"), episodes=4)
    add_study(db, "other", grid("Advice", "advice"), episodes=4)
    agent = untrained("advice", "gridworld")
    pending, running = ended_run(db, "offline", agent), ended_run(db, "offline", agent)
    other = ended_run(db, "other", agent)
    db.call(
        lambda s: s.execute(
            Evaluation.__table__.update()
            .where(Evaluation.run_id == running)
            .values(status="running", returns=[1.0])
        )
    )
    db.close()
    assert main(["evaluate", "--study", "offline", "--db", database_arg(path)]) == 0
    out = capsys.readouterr().out
    assert "1 left running" in out and "evaluated 2 runs, 0 failed" in out
    db = Database(app.state.settings.url)
    expected = direct(agent, "gridworld", 4, "fused")
    assert [evaluation(db, r).returns for r in (pending, running)] == [expected, expected]
    assert evaluation(db, other).status == "pending", "only the study asked for"
    assert main(["evaluate", "--study", "missing", "--db", database_arg(path)]) == 2
    db.close()


@pytest.fixture(autouse=True)
def _no_stray_processes():
    """Every test stops the processes it started."""
    yield
    import multiprocessing

    assert not [p for p in multiprocessing.active_children() if p.name == "coachable-evaluation"]


def test_a_live_run_that_ends_starts_its_evaluation_at_once(tmp_path):
    # The worker looks for queued evaluations once an hour here: only the run's end can start it.
    server = start_server(tmp_path / "coachable.db", evaluation_poll=3600.0)
    try:
        add_study(server.db, "woken", fast_condition(episodes_per_run=1, runs=1), episodes=3)
        token = join_training(server.url, "woken")

        async def train():
            page = SimulatedPage(server.ws_url, token)
            await page.open()
            await page.wait_type("training_end", timeout=60)
            await page.close()

        asyncio.run(train())

        def played(session):
            return session.scalars(
                select(Evaluation)
                .join(TrainingRun, Evaluation.run_id == TrainingRun.id)
                .join(Participant, TrainingRun.participant_id == Participant.id)
                .where(Participant.token_hash == token_hash(token))
            ).all()

        deadline = time.monotonic() + 60
        while (rows := server.db.call(played))[0].status != "done":
            assert time.monotonic() < deadline, f"the evaluation is still {rows[0].status}"
            time.sleep(0.2)
        (row,) = rows
        assert len(row.returns) == 3 and all(-200 <= r <= 0 for r in row.returns)
    finally:
        server.stop()
