"""HTTP routes of participants: joining a study, the current page, submitting a page."""

from __future__ import annotations

import math
import time
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Request
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, FiniteFloat
from sqlalchemy.orm import Session

from server.db.models import Participant, Study
from server.deps import CurrentParticipant, DbDep
from server.forms.schema import screening_checks
from server.participants.attention import router as attention_router
from server.participants.join_limit import JoinLimitDep, client_address
from server.participants.pages import page_answers, page_form
from server.participants.recruiting import external_id, link_parameters
from server.participants.service import (
    PageError,
    create_participant,
    current_page,
    describe_participant,
    submit_page,
)
from server.studies.service import get_study

router = APIRouter(prefix="/api", tags=["participants"])
TOO_MANY_JOINS = "too many participants joined from this address or this study just now; try again"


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
    parameters: Annotated[
        dict[Annotated[str, Field(max_length=40), Storable], Annotated[str, Storable]],
        Field(max_length=30),
    ] = Field(default_factory=dict)
    """The study link's query parameters; the recruiting platforms' and the study's
    ``url_parameters`` are kept with the participant, the others dropped."""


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
    kept = link_parameters(study, join.parameters)
    participant, token = create_participant(
        session, study, join.language, external_id(join.external_id, kept), kept
    )
    return {"token": token, **describe_participant(participant)}


@router.post("/studies/{slug}/participants", status_code=201)
async def join(
    slug: str, body: Join, request: Request, db: DbDep, limiter: JoinLimitDep
) -> dict[str, Any]:
    """Join a study: a token for the browser, the anonymous code and the first page.

    429 with ``Retry-After`` beyond the joins an address or the study may make per window.
    """
    wait = limiter.admit(client_address(request), slug, time.monotonic())
    if wait > 0:
        raise HTTPException(
            429,
            {"code": "too_many_joins", "message": TOO_MANY_JOINS},
            {"Retry-After": str(math.ceil(wait))},
        )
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


class AnswersRefused(ValueError):
    """Answers that the page's form does not take; ``errors`` names each field."""

    def __init__(self, errors: dict[str, str]) -> None:
        super().__init__("; ".join(f"answers.{field}: {error}" for field, error in errors.items()))
        self.errors = errors


def _submit(
    session: Session, participant_id: int, index: int, answers: dict[str, Any]
) -> dict[str, Any]:
    participant = session.get(Participant, participant_id, with_for_update=True)
    if index == participant.progress:  # another page is refused as wrong_page below
        study = session.get(Study, participant.study_id)
        page = current_page(participant)
        answers, errors = page_answers(study, participant, page, answers, participant.language)
        if errors:
            raise AnswersRefused(errors)
        form = page_form(study, participant, page)
        failed = form is not None and bool(screening_checks(form, answers))
        submit_page(session, participant, index, answers, failed)
        return describe_participant(participant)
    submit_page(session, participant, index, answers)
    return describe_participant(participant)


@router.post("/participant/pages/{index}")
async def submit(
    index: int, body: Submission, participant: CurrentParticipant, db: DbDep
) -> dict[str, Any]:
    """Submit the current page's answers (once), checked as the page's HTML form checks them;
    returns the participant's new state. 422 names every refused answer."""
    try:
        return await db.run(_submit, participant.id, index, body.answers)
    except AnswersRefused as err:
        detail = {"code": "invalid_answers", "message": str(err), "errors": err.errors}
        raise HTTPException(422, detail) from None
    except PageError as err:
        raise HTTPException(409, {"code": err.code, "message": str(err)}) from None


router.include_router(attention_router)
