"""Pilot participants in the database: marking them, the form of their page, deleting them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from envs import EnvSpec
from envs.spec import BUILTIN
from server.admin.withdrawal import participant_tables
from server.db.models import Condition, Participant, Study
from server.forms.schema import Form
from server.participants.pages import page_form
from server.participants.service import condition_position, current_page, participant_by_token
from server.studies.service import condition_env, condition_oracle

MAX_SPEED = 100.0
"""The most a pilot may speed a study's pace up."""


def pilot_study(session: Session, slug: str) -> Study:
    """The study ``slug``; LookupError if there is none."""
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise LookupError(f"no study called {slug!r}")
    return study


def set_pilot_speed(session: Session, slug: str, speed: float) -> None:
    """How much faster than its pace the study's pilot participants train from now on."""
    if not 0 < speed <= MAX_SPEED:
        raise ValueError(f"speed: must lie in (0, {MAX_SPEED:g}], got {speed:g}")
    pilot_study(session, slug).pilot_speed = float(speed)


def mark_pilot(session: Session, token: str) -> str:
    """Mark the participant whose browser holds ``token`` as a pilot; their code."""
    participant = participant_by_token(session, token)
    if participant is None:
        raise LookupError("no participant has this token")
    participant.pilot = True
    return participant.code


def form_of_page(session: Session, token: str) -> tuple[str, Form | None]:
    """The kind of the page the participant with ``token`` is on and its form (None: none)."""
    participant = participant_by_token(session, token)
    if participant is None:
        raise LookupError("no participant has this token")
    study = session.get(Study, participant.study_id)
    page = current_page(participant)
    return page.kind, page_form(study, participant, page)


@dataclass(frozen=True)
class PilotTeaching:
    """What a simulated participant needs to teach a condition: its env as the server makes it
    (env, env_kwargs, env_study) and the oracle that knows it."""

    env: EnvSpec
    oracle: str
    """``"module:callable"``, a model file or one of the four env names."""
    oracle_actions: list[list[float]] | None


def no_oracle(condition: Condition) -> str:
    """What to add to the study file so a simulated participant can teach ``condition``."""
    return (
        f"conditions[{condition.position}] ({condition.name}): {condition.env} has no oracle "
        "of its own, so a simulated participant cannot teach it; add oracle = "
        '"module:callable" (a function from the observation to the advised action), a model '
        f"file (.zip) or one of {', '.join(BUILTIN)} with oracle_actions to the condition in "
        "the study file"
    )


def check_pilotable(session: Session, slug: str) -> None:
    """ValueError naming the first condition no simulated teacher can teach, and what to add."""
    for condition in sorted(pilot_study(session, slug).conditions, key=lambda c: c.position):
        if condition_oracle(condition) is None:
            raise ValueError(no_oracle(condition))


def training_teaching(session: Session, token: str) -> PilotTeaching:
    """How the participant with ``token`` teaches the condition of the training they are in."""
    participant = participant_by_token(session, token)
    if participant is None:
        raise LookupError("no participant has this token")
    position = condition_position(participant, current_page(participant))
    if position is None:
        raise LookupError(f"the participant is on the {current_page(participant).kind} page")
    study = session.get(Study, participant.study_id)
    condition = next(c for c in study.conditions if c.position == position)
    oracle = condition_oracle(condition)
    if oracle is None:
        raise ValueError(no_oracle(condition))
    return PilotTeaching(condition_env(condition), *oracle)


def pilot_ids(session: Session, slug: str) -> list[int]:
    """The ids of the study's pilot participants."""
    study = pilot_study(session, slug)
    query = select(Participant.id).where(Participant.study_id == study.id, Participant.pilot)
    return list(session.scalars(query.order_by(Participant.id)))


def pilot_counts(session: Session, slug: str) -> dict[str, int]:
    """How many of the study's participants are pilots, and how many are not."""
    study = pilot_study(session, slug)
    rows = session.execute(
        select(Participant.pilot, func.count(Participant.id))
        .where(Participant.study_id == study.id)
        .group_by(Participant.pilot)
    ).all()
    counts = {bool(pilot): int(n) for pilot, n in rows}
    return {"pilots": counts.get(True, 0), "participants": counts.get(False, 0)}


def delete_pilots(session: Session, slug: str) -> dict[str, Any]:
    """Delete every pilot participant of the study with all their rows, in one transaction;
    how many participants and rows of each kind went. Real participants are not touched."""
    ids = pilot_ids(session, slug)
    deleted: dict[str, int] = {}
    for participant_id in ids:
        for name, model, where in participant_tables(participant_id):
            deleted[name] = (
                deleted.get(name, 0) + session.execute(delete(model).where(where)).rowcount
            )
    if ids:
        session.execute(delete(Participant).where(Participant.id.in_(ids)))
    return {"participants": len(ids), "deleted": deleted}
