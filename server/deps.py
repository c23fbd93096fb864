"""What routes depend on: the database, the settings, the participant behind a token."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request

from server.db.engine import Database
from server.db.models import Participant
from server.participants.service import participant_by_token
from server.settings import Settings


def get_db(request: Request) -> Database:
    """The app's database."""
    return request.app.state.db


def get_settings(request: Request) -> Settings:
    """The app's settings."""
    return request.app.state.settings


DbDep = Annotated[Database, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


async def current_participant(
    db: DbDep, authorization: Annotated[str | None, Header()] = None
) -> Participant:
    """The participant whose token is in ``Authorization: Bearer <token>``."""
    scheme, _, token = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not token:
        raise HTTPException(401, "send the participant token as 'Authorization: Bearer <token>'")
    participant = await db.run(participant_by_token, token.strip())
    if participant is None:
        raise HTTPException(401, "no participant has this token")
    return participant


CurrentParticipant = Annotated[Participant, Depends(current_participant)]
