"""HTTP routes of participants: joining a study, the current page, submitting a page."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, FiniteFloat
from sqlalchemy.orm import Session

from server.db.models import Participant
from server.deps import CurrentParticipant, DbDep
from server.participants.service import (
    PageError,
    create_participant,
    describe_participant,
    submit_page,
)
from server.studies.service import get_study

router = APIRouter(prefix="/api", tags=["participants"])


def storable(text: str) -> str:
    """Text every database keeps: PostgreSQL refuses the NUL character in text and JSON."""
    if "\x00" in text:
        raise ValueError("must not contain the NUL character")
    return text


Storable = AfterValidator(storable)
ANSWER_LENGTH = 100_000
"""The longest text answer a form may allow (``Question.max_length``)."""
# Constrained strings refuse lone surrogates, which no database or JSON encoder takes.
AnswerText = Annotated[str, Field(max_length=ANSWER_LENGTH), Storable]
Answer = AnswerText | int | FiniteFloat | bool | list[AnswerText] | None
"""One answer: text, a number (finite: JSON has no NaN), a choice, several choices."""


class Join(BaseModel):
    """A new participant's choices on the study link."""

    model_config = ConfigDict(extra="forbid")

    language: Annotated[str, Field(min_length=2, max_length=8), Storable] = "en"
    external_id: Annotated[str, Field(max_length=200), Storable] | None = None


class Submission(BaseModel):
    """The answers of one page."""

    model_config = ConfigDict(extra="forbid")

    answers: Annotated[
        dict[Annotated[str, Field(max_length=100), Storable], Answer], Field(max_length=200)
    ]


def _join(session: Session, slug: str, join: Join) -> dict[str, Any]:
    study = get_study(session, slug)
    if study is None:
        raise PageError("unknown_study", f"no study called {slug!r}")
    participant = create_participant(session, study, join.language, join.external_id)
    return {"token": participant.token, **describe_participant(participant)}


@router.post("/studies/{slug}/participants", status_code=201)
async def join(slug: str, body: Join, db: DbDep) -> dict[str, Any]:
    """Join a study: a token for the browser, the anonymous code and the first page."""
    try:
        return await db.run(_join, slug, body)
    except PageError as err:
        raise HTTPException(
            404 if err.code == "unknown_study" else 409, {"code": err.code, "message": str(err)}
        ) from None


@router.get("/participant")
async def me(participant: CurrentParticipant) -> dict[str, Any]:
    """The participant's code, condition order and current page."""
    return describe_participant(participant)


def _submit(
    session: Session, participant_id: int, index: int, answers: dict[str, Any]
) -> dict[str, Any]:
    participant = session.get(Participant, participant_id, with_for_update=True)
    submit_page(session, participant, index, answers)
    return describe_participant(participant)


@router.post("/participant/pages/{index}")
async def submit(
    index: int, body: Submission, participant: CurrentParticipant, db: DbDep
) -> dict[str, Any]:
    """Submit the current page's answers (once); returns the participant's new state."""
    try:
        return await db.run(_submit, participant.id, index, body.answers)
    except PageError as err:
        raise HTTPException(409, {"code": err.code, "message": str(err)}) from None
