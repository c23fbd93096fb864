"""Watching a study live: the monitor of every session and a read-only view of one screen
(the figures in ``server.admin.monitor``, the view in ``server.admin.live_view``)."""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any

from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import Response
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.websockets import WebSocketDisconnect

from server.admin.deps import CurrentAdmin
from server.admin.internal_token import HEADER, verify
from server.admin.live_relay import watch
from server.admin.live_view import LiveView, refuse_input, websocket_admin
from server.admin.monitor import app_hub, app_presence, live_rows
from server.admin.templates import page
from server.db.models import Participant, Study
from server.deps import DbDep
from server.live.protocol import CLOSE_POLICY

router = APIRouter(tags=["admin"])


@router.get("/api/admin/live")
async def api_live(request: Request, admin: CurrentAdmin, db: DbDep) -> dict[str, Any]:
    """Every live session of every live server process on the database, with its progress,
    its connection health and the process that holds it."""
    hub = app_hub(request.app)
    return {
        "t": request.app.state.clock.now(),
        "participants": await live_rows(hub, db, app_presence(request.app)),
    }


@router.get("/admin/monitor", include_in_schema=False)
async def monitor_page(admin: CurrentAdmin) -> Response:
    """The live monitor; its script polls ``/api/admin/live`` every second."""
    return page("monitor.html", admin=admin)


def live_target(session: Session, participant_id: int) -> dict[str, Any] | None:
    """Who a live view watches: the participant's code and study."""
    row = session.execute(
        select(Participant.code, Study.slug, Study.name)
        .join(Study, Study.id == Participant.study_id)
        .where(Participant.id == participant_id)
    ).first()
    return None if row is None else {"id": participant_id, "code": row[0], "study": row[1]}


@router.get("/admin/live/{participant_id}", include_in_schema=False)
async def live_page(participant_id: int, admin: CurrentAdmin, db: DbDep) -> Response:
    """The read-only live view of one participant's screen."""
    target = await db.run(live_target, participant_id)
    if target is None:
        raise HTTPException(404, f"no participant {participant_id}")
    return page("live.html", admin=admin, p=target)


def relayed_to_us(websocket: WebSocket, participant_id: int) -> bool:
    """True if another server process opened this live view with a valid internal token."""
    app = websocket.app
    presence, secret = app_presence(app), app.state.settings.internal_secret
    if presence is None or secret is None:
        return False
    token = websocket.headers.get(HEADER)
    now = app.state.clock.now()
    return verify(secret.get_secret_value(), token, presence.me.id, participant_id, now)


@router.websocket("/ws/admin/live/{participant_id}")
async def live_socket(websocket: WebSocket, participant_id: int) -> None:
    """Mirror one participant's frames and phase messages to a logged-in researcher, from
    whichever server process holds their session (``server.admin.live_relay``)."""
    await websocket.accept()
    internal = relayed_to_us(websocket, participant_id)
    if not internal and await websocket_admin(websocket) is None:
        await websocket.close(CLOSE_POLICY, "log in to the dashboard first")
        return
    hub = app_hub(websocket.app)
    if hub is None:
        await websocket.close(CLOSE_POLICY, "this server runs no live sessions")
        return
    view = LiveView(websocket, hub, participant_id)
    reader = asyncio.create_task(refuse_input(websocket))
    secret = websocket.app.state.settings.internal_secret
    try:
        if internal:  # another process relays: this process's own session only
            await view.run(reader)
        else:
            plain = None if secret is None else secret.get_secret_value()
            await watch(view, app_presence(websocket.app), plain, reader)
    except (WebSocketDisconnect, RuntimeError, OSError):
        pass
    finally:
        view.leave()
        if not reader.done():
            reader.cancel()
        elif reader.result() == "sent":
            with contextlib.suppress(Exception):
                await websocket.close(CLOSE_POLICY, "the live view is read-only")
