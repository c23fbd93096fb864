"""The evaluation queue in the database: queued at a run's end, claimed in order, recorded.

Every function takes a SQLAlchemy session (``Database.run`` or ``Database.call``). A row moves
``pending`` → ``running`` → ``done`` or ``failed``; a row left ``running`` by a server that
stopped goes back to ``pending`` (``requeue_running``) and is played again from its first
episode, so that its returns are exactly those of one uninterrupted evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from agents.registry import ALGORITHMS
from envs import EnvSpec
from server.db.models import (
    Checkpoint,
    Condition,
    Evaluation,
    Participant,
    Study,
    TrainingRun,
    utcnow,
)
from server.studies.service import condition_env

FIRST_SEED = 1_000_000
"""Evaluation episode ``i`` starts from seed ``FIRST_SEED + i``: every run's model is judged on
the same start states, so that the runs' evaluations can be compared pair by pair."""

STATUSES = ("pending", "running", "done", "failed")


@dataclass(frozen=True)
class EvaluationJob:
    """What a worker needs to play one evaluation: the checkpointed agent, env, model, seeds."""

    id: int
    run_id: int
    env: EnvSpec
    model: str
    episodes: int
    seed: int
    agent: bytes


def evaluated_model(requested: str, algorithm: str) -> str:
    """The model an evaluation plays: ``q`` needs a reward model, else the fused policy plays."""
    found = ALGORITHMS.get(algorithm)
    if requested == "q" and found is not None and not found.uses_reward:
        return "fused"
    return requested


def run_checkpoint(session: Session, run_id: int) -> Checkpoint | None:
    """The checkpoint a run saved at its end (None while it runs)."""
    return session.scalar(
        select(Checkpoint)
        .where(Checkpoint.run_id == run_id, Checkpoint.kind == "run")
        .order_by(Checkpoint.id.desc())
    )


def queue_evaluation(session: Session, run_id: int) -> Evaluation | None:
    """A pending evaluation of a training run that ended with a run checkpoint.

    None for a familiarization, a run without its end checkpoint, or a study that evaluates no
    episodes. A run is queued once. The model is the study's, except that ``q`` becomes
    ``fused`` for an algorithm without a reward model (the row then says ``fused``).
    """
    run = session.get(TrainingRun, run_id)
    if run is None or run.kind != "training":
        return None
    queued = session.scalar(select(Evaluation).where(Evaluation.run_id == run_id))
    if queued is not None:
        return queued
    ended = select(Checkpoint.id).where(Checkpoint.run_id == run_id, Checkpoint.kind == "run")
    if session.scalar(ended.limit(1)) is None:
        return None
    condition = session.get(Condition, run.condition_id)
    study = session.get(Study, condition.study_id)
    if study.evaluation_episodes <= 0:
        return None
    evaluation = Evaluation(
        run_id=run_id,
        model=evaluated_model(study.evaluation_model, condition.algorithm),
        episodes=study.evaluation_episodes,
        status="pending",
        returns=[],
        successes=[],
    )
    session.add(evaluation)
    session.flush()
    return evaluation


def _of_study(query: Any, study_id: int | None) -> Any:
    if study_id is None:
        return query
    runs = (
        select(TrainingRun.id)
        .join(Participant, Participant.id == TrainingRun.participant_id)
        .where(Participant.study_id == study_id)
    )
    return query.where(Evaluation.run_id.in_(runs))


def _restart(query: Any) -> Any:
    return query.values(status="pending", returns=[], successes=[], error=None, finished_at=None)


def requeue_running(session: Session, study_id: int | None = None) -> int:
    """Evaluations left running by a stopped server go back to pending; returns how many."""
    query = _of_study(update(Evaluation).where(Evaluation.status == "running"), study_id)
    return session.execute(_restart(query)).rowcount


def requeue(session: Session, evaluation_id: int) -> None:
    """One running evaluation goes back to pending (its worker is stopping)."""
    session.execute(
        _restart(
            update(Evaluation).where(Evaluation.id == evaluation_id, Evaluation.status == "running")
        )
    )


def retry_failed(session: Session, study_id: int | None = None) -> int:
    """Failed evaluations are queued again; returns how many."""
    query = _of_study(update(Evaluation).where(Evaluation.status == "failed"), study_id)
    return session.execute(_restart(query)).rowcount


def claim_next(session: Session, study_id: int | None = None) -> EvaluationJob | None:
    """The oldest pending evaluation, now marked running; None when nothing is pending."""
    while True:
        query = _of_study(select(Evaluation.id).where(Evaluation.status == "pending"), study_id)
        evaluation_id = session.scalar(query.order_by(Evaluation.id).limit(1))
        if evaluation_id is None:
            return None
        claimed = session.execute(
            update(Evaluation)
            .where(Evaluation.id == evaluation_id, Evaluation.status == "pending")
            .values(status="running", returns=[], successes=[], error=None)
        ).rowcount
        if not claimed:
            continue  # another process took it first
        evaluation = session.get(Evaluation, evaluation_id)
        run = session.get(TrainingRun, evaluation.run_id)
        condition = session.get(Condition, run.condition_id)
        checkpoint = run_checkpoint(session, run.id)
        if checkpoint is None:
            fail_evaluation(session, evaluation_id, "the run has no checkpoint of its end")
            continue
        return EvaluationJob(
            id=evaluation_id,
            run_id=run.id,
            env=condition_env(condition),
            model=evaluation.model,
            episodes=evaluation.episodes,
            seed=FIRST_SEED,
            agent=checkpoint.agent,
        )


def record_progress(
    session: Session, evaluation_id: int, returns: list[float], successes: list[bool | None]
) -> None:
    """The returns and successes of the episodes played so far."""
    session.execute(
        update(Evaluation)
        .where(Evaluation.id == evaluation_id, Evaluation.status == "running")
        .values(returns=list(returns), successes=list(successes))
    )


def finish_evaluation(
    session: Session, evaluation_id: int, returns: list[float], successes: list[bool | None]
) -> None:
    """Every episode was played: the evaluation is done."""
    session.execute(
        update(Evaluation)
        .where(Evaluation.id == evaluation_id)
        .values(
            status="done",
            returns=list(returns),
            successes=list(successes),
            error=None,
            finished_at=utcnow(),
        )
    )


def fail_evaluation(session: Session, evaluation_id: int, error: str) -> None:
    """The evaluation could not be played; ``error`` says why (the episodes so far are kept)."""
    session.execute(
        update(Evaluation)
        .where(Evaluation.id == evaluation_id)
        .values(status="failed", error=error, finished_at=utcnow())
    )


def pending_jobs(session: Session, study_id: int | None = None) -> list[tuple[int, int]]:
    """(id, episodes) of every pending evaluation, oldest first."""
    query = _of_study(
        select(Evaluation.id, Evaluation.episodes).where(Evaluation.status == "pending"), study_id
    )
    return [(i, n) for i, n in session.execute(query.order_by(Evaluation.id))]


def study_progress(session: Session, study_id: int) -> dict[str, Any]:
    """How far a study's evaluations are: rows per status, episodes played of all, failures."""
    columns = (Evaluation.id, Evaluation.run_id, Evaluation.episodes, Evaluation.status)
    query = _of_study(select(*columns, Evaluation.returns, Evaluation.error), study_id)
    rows = session.execute(query.order_by(Evaluation.id)).all()
    counts = {status: sum(r.status == status for r in rows) for status in STATUSES}
    return {
        **counts,
        "total": len(rows),
        "episodes_done": sum(
            r.episodes if r.status == "done" else len(r.returns or []) for r in rows
        ),
        "episodes_total": sum(r.episodes for r in rows),
        "finished": counts["pending"] == counts["running"] == 0,
        "failures": [
            {"evaluation": r.id, "run": r.run_id, "error": r.error}
            for r in rows
            if r.status == "failed"
        ],
    }
