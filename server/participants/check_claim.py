"""One pre-session check of a participant at a time, across every server process.

A page that opens ``/ws/check`` claims its participant's check in the database before anything
is measured; a second page of theirs (another tab, or a reconnect that reached another process
behind the proxy) finds the claim and is refused ``check_running``. The claim is released when
its check ends, and lapses by itself after the longest a check can last, so a process killed
mid-check keeps nobody from their check.

On PostgreSQL the participant's row is locked first (``FOR UPDATE``), so two claims of one
participant run one after the other; on SQLite the first statement that writes (the purge of
a lapsed claim) takes the database's write lock, which serialises them as well.
"""

from __future__ import annotations

from sqlalchemy import delete
from sqlalchemy.orm import Session

from server.db.models import CheckClaim, Participant

CLAIM_MARGIN_S = 30.0
"""Seconds a claim outlasts the check's own schedule (rendering its frames, a slow page)."""


def claim_check(
    session: Session, participant_id: int, holder: str, now: float, lasts: float
) -> bool:
    """Claim the participant's check for ``holder`` until ``now + lasts``; False if another
    check of theirs holds it."""
    session.get(Participant, participant_id, with_for_update=True)
    session.execute(
        delete(CheckClaim).where(
            CheckClaim.participant_id == participant_id, CheckClaim.expires < now
        )
    )
    if session.get(CheckClaim, participant_id) is not None:
        return False
    session.add(CheckClaim(participant_id=participant_id, holder=holder, expires=now + lasts))
    return True


def release_check(session: Session, participant_id: int, holder: str) -> None:
    """Release ``holder``'s claim (a claim that lapsed and was taken by another stays)."""
    session.execute(
        delete(CheckClaim).where(
            CheckClaim.participant_id == participant_id, CheckClaim.holder == holder
        )
    )
