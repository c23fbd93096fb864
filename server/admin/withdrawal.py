"""A participant withdraws: every row of their data is deleted, on a researcher's request.

Participants are told their data is used anonymously; the anonymous code they copied onto their
forms is what they give to withdraw. The researcher confirms by typing that code; then the
participant's steps, interactions, episodes, checkpoints, evaluations, runs, questionnaire
answers and the participant row go in one transaction. Files exported before stay as they are.

SQLite zeroes deleted rows (``secure_delete``, server/db/engine.py), but a commit is first
written to the WAL, whose older frames still hold the rows as they were: ``withdraw_now``
truncates the WAL after the transaction, so that nothing of the participant is left in the
database's files.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from server.db.engine import Database
from server.db.models import (
    AttentionEvent,
    Checkpoint,
    Episode,
    Evaluation,
    Interaction,
    Participant,
    PreferenceQuery,
    QuestionnaireResponse,
    Step,
    Study,
    TrainingRun,
)


class Mismatch(ValueError):
    """The code typed to confirm is not the participant's."""


def _runs(participant_id: int) -> Any:
    return select(TrainingRun.id).where(TrainingRun.participant_id == participant_id)


def _episodes(participant_id: int) -> Any:
    return select(Episode.id).where(Episode.run_id.in_(_runs(participant_id)))


def participant_tables(participant_id: int) -> list[tuple[str, Any, Any]]:
    """(name, model, the condition on its rows) of the participant's data, children first."""
    runs, episodes = _runs(participant_id), _episodes(participant_id)
    return [
        ("steps", Step, Step.episode_id.in_(episodes)),
        ("interactions", Interaction, Interaction.run_id.in_(runs)),
        ("preference queries", PreferenceQuery, PreferenceQuery.run_id.in_(runs)),
        ("attention events", AttentionEvent, AttentionEvent.participant_id == participant_id),
        ("checkpoints", Checkpoint, Checkpoint.run_id.in_(runs)),
        ("evaluations", Evaluation, Evaluation.run_id.in_(runs)),
        ("episodes", Episode, Episode.run_id.in_(runs)),
        ("runs", TrainingRun, TrainingRun.participant_id == participant_id),
        (
            "questionnaire answers",
            QuestionnaireResponse,
            QuestionnaireResponse.participant_id == participant_id,
        ),
    ]


def participant_by_code(session: Session, slug: str, code: str) -> int:
    """The id of the participant of study ``slug`` with ``code``; LookupError if none."""
    found = session.scalar(
        select(Participant.id)
        .join(Study, Study.id == Participant.study_id)
        .where(Study.slug == slug, Participant.code == code.strip().upper())
    )
    if found is None:
        raise LookupError(f"no participant {code.strip().upper()!r} in study {slug!r}")
    return found


def held_data(session: Session, participant_id: int) -> dict[str, int]:
    """How many rows of each kind the participant's data has."""
    return {
        name: session.scalar(select(func.count()).select_from(model).where(where)) or 0
        for name, model, where in participant_tables(participant_id)
    }


def withdraw(session: Session, participant_id: int, code: str) -> dict[str, Any]:
    """Delete the participant and all their data; what was deleted.

    LookupError if there is no such participant; ``Mismatch`` if ``code`` is not theirs (the
    researcher's confirmation), and then nothing is deleted.
    """
    row = session.execute(
        select(Participant, Study.slug)
        .join(Study, Study.id == Participant.study_id)
        .where(Participant.id == participant_id)
    ).first()
    if row is None:
        raise LookupError(f"no participant {participant_id}")
    participant, slug = row
    typed = code.strip().upper()
    if typed != participant.code:
        # Never name the right code: the confirmation is that the researcher has it.
        raise Mismatch(
            f"code: {typed!r} is not this participant's code; type the code they gave to confirm"
            if typed
            else "code: type the code the participant gave to confirm"
        )
    deleted = {}
    for name, model, where in participant_tables(participant_id):
        deleted[name] = session.execute(delete(model).where(where)).rowcount
    session.execute(delete(Participant).where(Participant.id == participant_id))
    return {"code": participant.code, "study": slug, "deleted": deleted}


async def withdraw_now(db: Database, participant_id: int, code: str) -> dict[str, Any]:
    """``withdraw`` in a transaction, then the WAL truncated (the rows' last copies gone)."""
    result = await db.run(withdraw, participant_id, code)
    await db.run_checkpoint()
    return result
