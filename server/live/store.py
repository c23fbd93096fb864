"""What a live session reads and writes: who connects, which run is next, episodes, events.

Every function takes a SQLAlchemy session and runs on the database thread
(``Database.run``). The run that comes next follows from the rows alone, so a new server
process picks up exactly where the last one stopped: an unfinished run resumes from its last
checkpoint, and the episode it was in is marked ``interrupted`` and played again.
"""

from __future__ import annotations

import secrets
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from agents.registry import resolve_config
from server.db.models import (
    Checkpoint,
    Episode,
    Interaction,
    Participant,
    PreferenceQuery,
    Study,
    TrainingRun,
    utcnow,
)
from server.evaluation.queue import queue_evaluation
from server.live.condition import LiveCondition, live_condition
from server.live.protocol import Fatal
from server.live.status import LiveParticipant, RunPlan
from server.participants.service import advance, current_page, participant_by_token


class LiveRefusal(Exception):
    """A page that cannot train now; ``code`` and the message go back to it."""

    def __init__(self, code: Fatal, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def find_live_participant(session: Session, token: str) -> LiveParticipant:
    """The participant with ``token`` on a training page; LiveRefusal otherwise."""
    participant = participant_by_token(session, token)
    if participant is None:
        raise LiveRefusal(Fatal.UNKNOWN_TOKEN, "no participant has this token")
    page = current_page(participant)
    if page.kind != "training" or page.condition is None:
        raise LiveRefusal(
            Fatal.NOT_TRAINING, f"the participant is on the {page.kind} page, not in a training"
        )
    study = session.get(Study, participant.study_id)
    position = participant.condition_order[page.condition]
    condition = live_condition(next(c for c in study.conditions if c.position == position))
    if participant.pilot:
        condition = condition.faster(study.pilot_speed)
    return LiveParticipant(participant.id, participant.code, participant.progress, condition)


def _new_run(
    session: Session, participant_id: int, condition: LiveCondition, kind: str, number: int
) -> RunPlan:
    run = TrainingRun(
        participant_id=participant_id,
        condition_id=condition.id,
        kind=kind,
        number=number,
        seed=secrets.randbelow(2**31),
        config=resolve_config(condition.algorithm, condition.env, condition.hyperparameters),
    )
    session.add(run)
    session.flush()
    episodes = 1 if kind == "familiarization" else condition.episodes
    return RunPlan(run.id, kind, number, run.seed, episodes, 0, 0, None)


RESUMABLE = ("running", "interrupted")
"""Run statuses the next hello resumes: the session is gone (a restart, a failure)."""


def _resume_run(session: Session, run: TrainingRun, condition: LiveCondition) -> RunPlan:
    session.execute(
        update(Episode)
        .where(Episode.run_id == run.id, Episode.outcome.is_(None))
        .values(outcome="interrupted", t_ended=Episode.t_started)
    )
    run.status = "running"
    started = session.scalar(
        select(Episode.index).where(Episode.run_id == run.id).order_by(Episode.index.desc())
    )
    next_index = 0 if started is None else started + 1
    if run.kind == "familiarization":
        # Nothing learned in the familiarization is kept: it starts over with a fresh agent.
        return RunPlan(run.id, run.kind, run.number, run.seed, 1, 0, next_index, None)
    checkpoint = session.scalar(
        select(Checkpoint).where(Checkpoint.run_id == run.id).order_by(Checkpoint.id.desc())
    )
    if checkpoint is None:
        return RunPlan(
            run.id, run.kind, run.number, run.seed, condition.episodes, 0, next_index, None
        )
    return RunPlan(
        run.id,
        run.kind,
        run.number,
        run.seed,
        condition.episodes,
        checkpoint.episodes_done,
        next_index,
        checkpoint.agent,
    )


def next_run(session: Session, participant_id: int, condition: LiveCondition) -> RunPlan | None:
    """The run to play now: the unfinished one, the familiarization, the next training run, or
    None when every run of the condition is done."""
    runs = list(
        session.scalars(
            select(TrainingRun)
            .where(
                TrainingRun.participant_id == participant_id,
                TrainingRun.condition_id == condition.id,
            )
            .order_by(TrainingRun.id)
        )
    )
    running = [r for r in runs if r.status in RESUMABLE]
    if running:
        return _resume_run(session, running[-1], condition)
    if condition.familiarization and not any(r.kind == "familiarization" for r in runs):
        return _new_run(session, participant_id, condition, "familiarization", 1)
    done = sum(1 for r in runs if r.kind == "training")
    if done < condition.runs:
        return _new_run(session, participant_id, condition, "training", done + 1)
    return None


def start_episode(
    session: Session, run_id: int, index: int, number: int, seed: int, t: float
) -> int:
    """A new episode row; returns its id."""
    episode = Episode(run_id=run_id, index=index, number=number, seed=seed, t_started=t)
    session.add(episode)
    session.flush()
    return episode.id


def end_episode(session: Session, episode_id: int, values: dict[str, Any]) -> None:
    """Record how an episode ended."""
    session.execute(update(Episode).where(Episode.id == episode_id).values(**values))


def save_checkpoint(
    session: Session, run_id: int, kind: str, episodes_done: int, episode_index: int, agent: bytes
) -> None:
    """Store the agent's learning state and the run's progress with it."""
    session.add(
        Checkpoint(
            run_id=run_id,
            kind=kind,
            episodes_done=episodes_done,
            episode_index=episode_index,
            agent=agent,
        )
    )
    session.execute(
        update(TrainingRun).where(TrainingRun.id == run_id).values(episodes_done=episodes_done)
    )


def end_run(session: Session, run_id: int, status: str, values: dict[str, Any]) -> None:
    """Close a run: ``completed`` or ``finished_early``.

    A training run that saved its end checkpoint gets its evaluation queued in the same
    transaction, so no run can end without one.
    """
    session.execute(
        update(TrainingRun)
        .where(TrainingRun.id == run_id)
        .values(status=status, ended_at=utcnow(), **values)
    )
    queue_evaluation(session, run_id)


def interrupt_run(session: Session, run_id: int, t: float) -> None:
    """The session stopped with an error: its episode is ``interrupted`` at ``t`` and the run
    ``interrupted`` until the next hello resumes it from its last checkpoint."""
    session.execute(
        update(Episode)
        .where(Episode.run_id == run_id, Episode.outcome.is_(None))
        .values(outcome="interrupted", t_ended=t)
    )
    session.execute(
        update(TrainingRun)
        .where(TrainingRun.id == run_id, TrainingRun.status == "running")
        .values(status="interrupted")
    )


def record_clock(session: Session, run_id: int, values: dict[str, Any]) -> None:
    """The latest clock-sync figures of a run's connection."""
    session.execute(update(TrainingRun).where(TrainingRun.id == run_id).values(**values))


def add_interaction(session: Session, row: dict[str, Any]) -> bool:
    """Store one event; False (and nothing stored) if its id was seen in the run before."""
    seen = session.scalar(
        select(Interaction.id).where(
            Interaction.run_id == row["run_id"], Interaction.client_id == row["client_id"]
        )
    )
    if seen is not None:
        return False
    session.add(Interaction(**row))
    return True


def run_event_ids(session: Session, run_id: int) -> list[str]:
    """The browser ids of every event stored for a run (to refuse replays after a restart)."""
    return list(session.scalars(select(Interaction.client_id).where(Interaction.run_id == run_id)))


def add_frames(
    session: Session, participant_id: int, run_id: int, sent: int, shown: int, dropped: int
) -> None:
    """Add an episode's frame counts to its run and participant."""
    for model, key in ((TrainingRun, run_id), (Participant, participant_id)):
        session.execute(
            update(model)
            .where(model.id == key)
            .values(
                frames_sent=model.frames_sent + sent,
                frames_shown=model.frames_shown + shown,
                frames_dropped=model.frames_dropped + dropped,
            )
        )


def finish_training(session: Session, participant_id: int, page: int) -> int:
    """Every run is done: move the participant past the training page; returns their page."""
    participant = session.get(Participant, participant_id)
    if participant.progress == page:
        advance(participant)
    return participant.progress


def add_query(session: Session, row: dict[str, Any]) -> None:
    """Store a preference query as it was sent (its answer comes later)."""
    session.add(PreferenceQuery(**row))


def answer_query(session: Session, run_id: int, query: int, values: dict[str, Any]) -> None:
    """Store the answer to query ``query`` of run ``run_id``."""
    session.execute(
        update(PreferenceQuery)
        .where(PreferenceQuery.run_id == run_id, PreferenceQuery.query == query)
        .values(**values)
    )


def run_queries(session: Session, run_id: int) -> tuple[int, list[int]]:
    """How many preference queries run ``run_id`` asked, and the ids of those answered."""
    rows = session.execute(
        select(PreferenceQuery.query, PreferenceQuery.answer).where(
            PreferenceQuery.run_id == run_id
        )
    ).all()
    return len(rows), [q for q, answer in rows if answer is not None]
