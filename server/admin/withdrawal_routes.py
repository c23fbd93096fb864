"""Withdrawing a participant from the dashboard: the participant page's form and the API."""

from __future__ import annotations

import logging
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import RedirectResponse, Response
from pydantic import BaseModel, ConfigDict, Field

from server.admin.deps import CurrentAdmin
from server.admin.monitor import app_hub, app_presence
from server.admin.replay_routes import found_participant
from server.admin.templates import page
from server.admin.withdrawal import Mismatch, held_data, withdraw_now
from server.deps import DbDep
from server.live.presence import sessions_elsewhere

router = APIRouter(tags=["admin"])
log = logging.getLogger(__name__)

TRAINING_NOW = (
    "the participant is training right now; withdraw them once their session has ended "
    "(the live monitor shows it)"
)


async def training_now(request: Request, db: Any, participant_id: int) -> bool:
    """True while this server process, or another live one on the database, runs the
    participant's live session (the others as of their last heartbeat)."""
    hub = app_hub(request.app)
    if hub is not None and participant_id in hub.sessions:
        return True
    presence = app_presence(request.app)
    me = None if presence is None else presence.me.id
    stale = request.app.state.settings.presence_stale_s
    fresh_since = request.app.state.clock.now() - stale
    return bool(await db.run(sessions_elsewhere, me, fresh_since, participant_id))


async def withdrawn(
    request: Request, admin: Any, db: Any, participant_id: int, code: str
) -> dict[str, Any]:
    """Delete the participant's data; HTTPException 404 / 409, ``Mismatch`` for a wrong code."""
    if await training_now(request, db, participant_id):
        raise HTTPException(409, TRAINING_NOW)
    try:
        result = await withdraw_now(db, participant_id, code)
    except LookupError as err:
        raise HTTPException(404, str(err)) from None
    # The code is not logged: it would tie the log to the forms the participant filled in.
    log.info(
        "participant #%d of study %s withdrawn by %s: %s",
        participant_id,
        result["study"],
        admin.username,
        ", ".join(f"{n} {name}" for name, n in result["deleted"].items()),
    )
    return result


async def participant_page_with(
    db: Any, admin: Any, participant_id: int, error: str, status_code: int
) -> Response:
    record = await found_participant(db, participant_id)
    held = await db.run(held_data, participant_id)
    return page(
        "participant.html", status_code=status_code, admin=admin, p=record, held=held, error=error
    )


@router.post("/admin/participants/{participant_id}/withdraw", include_in_schema=False)
async def withdraw_form(
    participant_id: int,
    request: Request,
    admin: CurrentAdmin,
    db: DbDep,
    code: Annotated[str, Form()] = "",
) -> Response:
    """Delete the participant's data once the researcher typed their code; back to the list."""
    try:
        result = await withdrawn(request, admin, db, participant_id, code)
    except Mismatch as err:
        return await participant_page_with(db, admin, participant_id, str(err), 400)
    except HTTPException as err:
        if err.status_code != 409:
            raise
        return await participant_page_with(db, admin, participant_id, err.detail, 409)
    # No code in the URL: the access log keeps every URL.
    query = urlencode({"study": result["study"], "withdrawn": "1"})
    return RedirectResponse(f"/admin/participants?{query}", status_code=303)


class Confirmation(BaseModel):
    """The body of a withdrawal through the API: the participant's code, to confirm."""

    model_config = ConfigDict(extra="forbid")

    code: Annotated[str, Field(max_length=32, description="the participant's code")]


CODE_IN_URL = (
    'send the participant\'s code in the request body, as JSON {"code": "..."}, not in the URL '
    "(which access logs keep)"
)


@router.delete("/api/admin/participants/{participant_id}")
async def api_withdraw(
    participant_id: int,
    request: Request,
    admin: CurrentAdmin,
    db: DbDep,
    body: Confirmation | None = None,
) -> dict[str, Any]:
    """Delete a participant and all their data (a withdrawal); the rows deleted, by kind.

    The code comes in the body (``{"code": "..."}``); a code in the query is refused (400).
    """
    if "code" in request.query_params or body is None:
        raise HTTPException(400, CODE_IN_URL)
    try:
        return await withdrawn(request, admin, db, participant_id, body.code)
    except Mismatch as err:
        raise HTTPException(400, str(err)) from None
