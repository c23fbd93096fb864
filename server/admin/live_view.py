"""A researcher's read-only live view of one participant's screen.

It mirrors the frames and phase messages the participant is sent through the session's viewer
queues (``LiveSession.add_viewer``), which drop their oldest messages rather than hold the
session up, and adds the interactions as they are committed.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit

from fastapi import WebSocket
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.websockets import WebSocketDisconnect

from server.admin.accounts import Admin, admin_by_cookie
from server.admin.deps import COOKIE
from server.db.models import Interaction
from server.live.hub import LiveHub
from server.live.session import LiveSession
from server.live.viewers import Viewer

INTERACTION_POLL = 0.5
"""Seconds between two looks for newly committed interactions while a live view is open."""


def same_origin(websocket: WebSocket) -> bool:
    """True unless the browser says the socket was opened by a page of another site."""
    origin = websocket.headers.get("origin")
    return origin is None or urlsplit(origin).netloc == websocket.headers.get("host")


async def websocket_admin(websocket: WebSocket) -> Admin | None:
    """The logged-in admin behind a WebSocket's session cookie, if any."""
    token = websocket.cookies.get(COOKIE)
    if not token or not same_origin(websocket):
        return None
    app = websocket.app
    return await app.state.db.run(admin_by_cookie, token, app.state.clock.now())


def new_interactions(session: Session, episode_id: int, after: int) -> list[dict[str, Any]]:
    """The episode's interactions committed after id ``after``, in order."""
    rows = session.scalars(
        select(Interaction)
        .where(Interaction.episode_id == episode_id, Interaction.id > after)
        .order_by(Interaction.id)
    )
    return [
        {
            "type": "interaction",
            "id": i.id,
            "kind": i.kind,
            "value": i.value,
            "action": i.action,
            "step": i.step,
            "accepted": i.accepted,
            "reason": i.reason,
            "t_server": i.t_server,
            "credited": i.credited,
        }
        for i in rows
    ]


async def refuse_input(websocket: WebSocket) -> str:
    """Wait until the viewer goes away or sends something (a live view is read-only)."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError):
        message = await websocket.receive()
        if message["type"] != "websocket.disconnect":
            return "sent"
    return "gone"


def drain(queue: asyncio.Queue[str | bytes]) -> list[str | bytes]:
    """Everything waiting in ``queue``, taken out."""
    items = []
    while not queue.empty():
        items.append(queue.get_nowait())
    return items


class LiveView:
    """One researcher's live view: follows the participant's session, whichever is current."""

    def __init__(self, websocket: WebSocket, hub: LiveHub, participant_id: int) -> None:
        self.websocket = websocket
        self.hub = hub
        self.participant_id = participant_id
        self.session: LiveSession | None = None
        self.viewer: Viewer | None = None
        self.episode_id: int | None = None
        self.last_interaction = 0
        self.polled = 0.0
        self.caught_up = False
        """True once the interactions from before the view opened were sent."""
        self.followed = False

    def follow(self) -> list[str | bytes]:
        """Attach to the participant's current session; what to send if it changed."""
        current = self.hub.sessions.get(self.participant_id)
        if current is self.session and self.followed:
            return []
        self.followed = True
        # What the ended session sent last (its training end) still goes out.
        left = [] if self.viewer is None else drain(self.viewer.queue)
        self.leave()
        self.session = current
        if current is None:
            return [*left, '{"type": "idle"}']
        self.viewer = current.add_viewer()
        # The first look for interactions waits a moment, until the welcome (with the
        # action names) has gone out.
        self.polled = self.hub.clock.now()
        return [*left, '{"type": "watching"}']

    def leave(self) -> None:
        """Stop receiving the session's messages."""
        if self.session is not None and self.viewer is not None:
            self.session.remove_viewer(self.viewer)
        self.session, self.viewer = None, None

    async def send(self, data: str | bytes) -> None:
        """Send one message to the researcher's browser."""
        if isinstance(data, bytes):
            await self.websocket.send_bytes(data)
        else:
            await self.websocket.send_text(data)

    async def interactions(self) -> None:
        """Send what the participant pressed in the current episode since the last look."""
        ep = None if self.session is None else self.session.state.episode
        plan = None if self.session is None else self.session.state.plan
        if ep is None or plan is None:
            self.caught_up = True
            return
        if ep.episode_id != self.episode_id:
            self.episode_id, self.last_interaction = ep.episode_id, 0
        rows = await self.hub.db.run(new_interactions, ep.episode_id, self.last_interaction)
        for row in rows:
            self.last_interaction = row["id"]
            where = {"phase": plan.kind, "run": plan.number, "episode": ep.number}
            await self.send(json.dumps({**row, **where, "live": self.caught_up}))
        self.caught_up = True

    async def run(
        self, reader: asyncio.Task[str], until: Callable[[], bool] = lambda: False
    ) -> None:
        """Forward the session's messages until the viewer goes away or sends something (or
        ``until()``: the participant trains on another process)."""
        self.followed = False  # a view that comes back from a relay says where it is again
        while not reader.done() and not until():
            for data in self.follow():
                await self.send(data)
            now = self.hub.clock.now()
            if now - self.polled >= INTERACTION_POLL:
                self.polled = now
                await self.interactions()
            if self.viewer is None:
                await asyncio.wait({reader}, timeout=INTERACTION_POLL)
                continue
            with contextlib.suppress(TimeoutError):
                await self.send(await asyncio.wait_for(self.viewer.queue.get(), INTERACTION_POLL))
