"""Participants in the database: joining a study, the condition order, moving through the pages."""

from __future__ import annotations

import hashlib
import random
import secrets
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from server.db.models import Participant, QuestionnaireResponse, Study, utcnow
from server.participants.check import check_at_join
from server.participants.flow import QUESTIONNAIRES, Page, study_flow
from server.participants.recruiting import screen_out, screens_out
from server.security import new_token

CODE_ALPHABET = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789"
"""Letters and digits that cannot be mistaken for each other (no I/1, O/0)."""
CODE_LENGTH = 8


class PageError(ValueError):
    """A page submission that does not fit the participant's progress."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


def balanced_latin_square(n: int) -> list[list[int]]:
    """Condition orders in which each condition precedes each other equally often (Williams).

    The first row is 0, 1, n-1, 2, n-2, ...; row r adds r to it modulo n. For odd n the
    reversed rows are added, since n rows alone cannot balance the carry-over.
    """
    if n < 1:
        raise ValueError(f"need at least one condition, got {n}")
    first, low, high = [0], 1, n - 1
    while len(first) < n:
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def assign_order(study: Study, index: int, rng: random.Random) -> list[int]:
    """The condition order of the study's ``index``-th participant (counted from 0)."""
    positions = [c.position for c in study.conditions]
    if study.condition_order == "fixed":
        return positions
    if study.condition_order == "latin":
        square = balanced_latin_square(len(positions))
        return [positions[i] for i in square[index % len(square)]]
    order = positions[:]
    rng.shuffle(order)
    return order


def _new_code(session: Session) -> str:
    while True:
        code = "".join(secrets.choice(CODE_ALPHABET) for _ in range(CODE_LENGTH))
        if session.scalar(select(Participant.id).where(Participant.code == code)) is None:
            return code


def joined_count(session: Session, study: Study) -> int:
    """How many participants have joined ``study``, consented or not."""
    count = session.scalar(
        select(func.count(Participant.id)).where(Participant.study_id == study.id)
    )
    return int(count or 0)


def participant_count(session: Session, study: Study) -> int:
    """How many participants of ``study`` have consented: those its cap counts.

    A join alone takes no place, so a script that joins without going on fills no study.
    """
    consented = select(QuestionnaireResponse.participant_id).where(
        QuestionnaireResponse.name == "consent"
    )
    count = session.scalar(
        select(func.count(Participant.id)).where(
            Participant.study_id == study.id, Participant.id.in_(consented)
        )
    )
    return int(count or 0)


def is_full(session: Session, study: Study) -> bool:
    """True when the study has a participant cap and that many participants have consented."""
    cap = study.participant_cap
    return cap is not None and participant_count(session, study) >= cap


def _hold_places(session: Session, study: Study) -> tuple[bool, int | None]:
    """Lock the study's row until the transaction ends; its ``is_open`` and cap as they are now.

    Two joins for the last place queue here, so the count that follows sees every earlier join
    and the insert goes into the same transaction. A write, not ``SELECT ... FOR UPDATE`` (which
    SQLite ignores): it takes PostgreSQL's row lock and SQLite's write lock alike.
    """
    session.execute(
        update(Study)
        .where(Study.id == study.id)
        .values(participant_cap=Study.participant_cap)
        .execution_options(synchronize_session=False)
    )
    row = session.execute(
        select(Study.is_open, Study.participant_cap).where(Study.id == study.id)
    ).one()
    return bool(row.is_open), row.participant_cap


def token_hash(token: str) -> str:
    """What the database keeps of a participant's token: its SHA-256, as for the dashboard's
    session cookies (server/admin/accounts.py)."""
    return hashlib.sha256(token.encode()).hexdigest()


def create_participant(
    session: Session,
    study: Study,
    language: str = "en",
    external_id: str | None = None,
    platform: dict[str, str] | None = None,
) -> tuple[Participant, str]:
    """A new participant of ``study`` with an anonymous code and an order; the participant and
    their secret token, which only its hash is stored of (so it is returned only here).

    PageError ``study_closed`` or ``study_full`` when the study takes nobody (more).
    """
    is_open, cap = _hold_places(session, study)
    if not is_open:
        raise PageError("study_closed", f"the study {study.slug!r} does not take participants")
    if language not in study.languages:
        raise PageError("bad_language", f"language {language!r} is not one of {study.languages}")
    if cap is not None and participant_count(session, study) >= cap:
        raise PageError("study_full", f"the study {study.slug!r} has its {cap} participants")
    count = joined_count(session, study)
    token = new_token()
    participant = Participant(
        study_id=study.id,
        token_hash=token_hash(token),
        code=_new_code(session),
        external_id=external_id,
        platform=platform or None,
        pre_check=check_at_join(study),
        language=language,
        condition_order=assign_order(study, count, random.Random(secrets.randbits(64))),
        progress=0,
    )
    session.add(participant)
    session.flush()
    return participant, token


def participant_by_token(session: Session, token: str) -> Participant | None:
    """The participant whose browser holds ``token`` (looked up by its hash)."""
    return session.scalar(select(Participant).where(Participant.token_hash == token_hash(token)))


def participant_pages(participant: Participant) -> list[Page]:
    """The participant's whole flow."""
    return study_flow(len(participant.condition_order), participant.pre_check is not None)


def current_page(participant: Participant) -> Page:
    """The page the participant is on."""
    pages = participant_pages(participant)
    return pages[min(participant.progress, len(pages) - 1)]


def condition_position(participant: Participant, page: Page) -> int | None:
    """The study position of the condition a page belongs to."""
    return None if page.condition is None else participant.condition_order[page.condition]


def _current(participant: Participant, index: int) -> Page:
    """The current page, which the page ``index`` a browser submits must be."""
    if participant.screened_out is not None:
        raise PageError("screened_out", "the participant was screened out of the study")
    if index != participant.progress:
        raise PageError(
            "wrong_page", f"page {index} is not the current page ({participant.progress})"
        )
    return current_page(participant)


def answered(session: Session, participant: Participant, index: int) -> bool:
    """True when the answers of the participant's page ``index`` are stored."""
    found = session.scalar(
        select(QuestionnaireResponse.id).where(
            QuestionnaireResponse.participant_id == participant.id,
            QuestionnaireResponse.page == index,
        )
    )
    return found is not None


def _store_answers(
    session: Session, participant: Participant, index: int, page: Page, answers: dict[str, Any]
) -> None:
    condition_id = None
    position = condition_position(participant, page)
    if position is not None:
        study = session.get(Study, participant.study_id)
        condition_id = next(c.id for c in study.conditions if c.position == position)
    session.add(
        QuestionnaireResponse(
            participant_id=participant.id,
            page=index,
            name=page.kind,
            condition_id=condition_id,
            answers=answers,
        )
    )


def give_consent(session: Session, participant: Participant, index: int) -> None:
    """Store the consent given on page ``index`` and stay there: the ID code is shown next.

    The consent page has two screens, the information with the consent, then the anonymous ID
    code; the stored consent tells them apart, so a reload shows the same screen (and the same
    code) until the participant confirms the code with :func:`confirm_code`.
    """
    page = _current(participant, index)
    if page.kind != "consent":
        raise PageError("wrong_page", f"page {index} is the {page.kind} page, not the consent")
    if not answered(session, participant, index):
        _take_place(session, participant)
        _store_answers(session, participant, index, page, {"consent": True})


def _take_place(session: Session, participant: Participant) -> None:
    """Count the participant against the study's cap, who is consenting now; PageError
    ``study_full`` if the places went to others who consented first (the study's row is
    locked until the consent is stored, as for a join)."""
    study = session.get(Study, participant.study_id)
    _, cap = _hold_places(session, study)
    if cap is not None and participant_count(session, study) >= cap:
        raise PageError("study_full", f"the study {study.slug!r} has its {cap} participants")


def code_due(session: Session, participant: Participant) -> bool:
    """True when the participant has consented and is to note their ID code."""
    page = current_page(participant)
    return page.kind == "consent" and answered(session, participant, participant.progress)


def confirm_code(session: Session, participant: Participant, index: int) -> Page:
    """The participant has noted the ID code shown after consenting on page ``index``: go on."""
    page = _current(participant, index)
    if page.kind != "consent" or not answered(session, participant, index):
        raise PageError("no_consent", "the ID code comes after the participant's consent")
    return advance(participant)


def submit_page(
    session: Session,
    participant: Participant,
    index: int,
    answers: dict[str, Any],
    failed_screening: bool = False,
) -> Page:
    """Store the answers of page ``index`` and move on; returns the next page.

    Only the current page can be submitted, once; the training page ends through the live
    session and the check page through its own socket, never by a form. Consent given on the
    consent page's first screen (:func:`give_consent`) is kept as it is. ``failed_screening``:
    the answers fail an attention check that screens out (``screening_checks``), and the study
    has a screen-out.
    """
    page = _current(participant, index)
    if page.kind in ("check", "training", "done"):
        raise PageError("not_a_form", f"the {page.kind} page cannot be submitted")
    if page.kind == "consent" and answered(session, participant, index):
        return advance(participant)
    refused = page.kind == "consent" and answers.get("consent") is False
    if refused and screens_out(session.get(Study, participant.study_id)):
        screen_out(participant, "consent_refused")
        return page
    if page.kind == "consent" and answers.get("consent") is not True:
        raise PageError("no_consent", "the study needs the participant's consent to go on")
    if page.kind == "consent":
        _take_place(session, participant)
    if page.kind in QUESTIONNAIRES:
        _store_answers(session, participant, index, page, answers)
    if failed_screening and screens_out(session.get(Study, participant.study_id)):
        # The answers are kept (the check's too); the participant goes no further.
        screen_out(participant, "attention_check")
        return page
    return advance(participant)


def advance(participant: Participant) -> Page:
    """Move the participant to the next page; returns it."""
    participant.progress += 1
    page = current_page(participant)
    if page.kind == "done" and participant.finished_at is None:
        participant.finished_at = utcnow()
    return page


def describe_participant(participant: Participant) -> dict[str, Any]:
    """The participant's state as their page needs it."""
    page = current_page(participant)
    return {
        "code": participant.code,
        "language": participant.language,
        "condition_order": participant.condition_order,
        "progress": participant.progress,
        "pages": len(participant_pages(participant)),
        "screened_out": participant.screened_out,
        "page": {
            "index": participant.progress,
            "kind": page.kind,
            "condition": condition_position(participant, page),
        },
    }
