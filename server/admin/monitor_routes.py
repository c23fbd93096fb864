"""Watching a study live: the monitor of every session and a read-only view of one screen.

The monitor reads the live sessions of this server process (``LiveHub.sessions``) where they
are, on the event loop, and adds from the database what the sessions do not keep: the
participant's page and study, and the interactions committed in the current episode. The live
view mirrors the frames a participant is sent through the session's viewer queues
(``LiveSession.add_viewer``), which drop their oldest messages rather than hold the session up.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections import Counter
from typing import Any
from urllib.parse import urlsplit

from fastapi import APIRouter, HTTPException, Request, WebSocket
from fastapi.responses import Response
from sqlalchemy import func, select
from sqlalchemy.orm import Session
from starlette.websockets import WebSocketDisconnect

from server.admin.accounts import Admin, admin_by_cookie
from server.admin.deps import COOKIE, CurrentAdmin
from server.admin.templates import page
from server.db.models import Interaction, Participant, Study
from server.deps import DbDep
from server.live.connection import CLOSE_POLICY
from server.live.hub import LiveHub
from server.live.scheduler import lateness_summary
from server.live.session import EpisodeState, LiveSession, Viewer
from server.participants.service import current_page, participant_pages

router = APIRouter(tags=["admin"])

RATE_WINDOW = 5.0
"""Seconds over which the monitor's step rate is measured."""
INTERACTION_POLL = 0.5
"""Seconds between two looks for newly committed interactions while a live view is open."""


# -- the figures of one session ------------------------------------------------------------------


def step_rate(steps: list[tuple[float, float]], now: float, window: float = RATE_WINDOW) -> float:
    """Steps per second over the last ``window`` seconds, from (due, sent) times of the steps.

    The steps sent in the window, counted from the deadline of the first of them up to
    ``now``: a session that stalls shows its rate falling instead of keeping the last one, and
    a late first step (the episode's start) does not make the rate look faster than the pace.
    """
    recent = sorted((due, sent) for due, sent in steps if now - window <= sent <= now)
    if len(recent) < 2 or now <= recent[0][0]:
        return 0.0
    return (len(recent) - 1) / (now - recent[0][0])


def step_times(ep: EpisodeState) -> list[tuple[float, float]]:
    """When each step of the episode was due and when its first frame went out."""
    return [
        (due, first.t_sent)
        for step, due in ep.due.items()
        if (first := ep.screen.first_frame(step)) is not None
    ]


def episode_lateness(ep: EpisodeState) -> dict[str, float | None]:
    """p50, p99 and max lateness (ms) of the episode's steps so far: sent minus due."""
    late = [sent - due for due, sent in step_times(ep)]
    if not late:
        return {"p50": None, "p99": None, "max": None}
    return lateness_summary(late)


def ms(seconds: float | None) -> float | None:
    """Seconds as milliseconds, None kept."""
    return None if seconds is None else seconds * 1000.0


def connection_health(session: LiveSession, loop_time: float) -> dict[str, Any]:
    """The page's connection: state, grace left, round trips and the browser clock's offset."""
    conn = session.connection
    health: dict[str, Any] = {
        "state": "connected",
        "grace_left": None,
        "rtt_min_ms": None,
        "rtt_recent_ms": None,
        "offset_ms": None,
        "drift_ppm": None,
    }
    if not session.connected:
        health["state"] = "reconnecting"
        health["grace_left"] = session.grace_left(loop_time)
        return health
    sync = conn.sync
    if not sync.synced:
        health["state"] = "syncing"
        return health
    health.update(
        rtt_min_ms=ms(sync.rtt_min),
        rtt_recent_ms=ms(sync.recent_rtt),
        offset_ms=ms(sync.offset()),
        drift_ppm=sync.drift_ppm,
    )
    return health


def session_figures(session: LiveSession, now: float, loop_time: float) -> dict[str, Any]:
    """What the monitor shows of one live session, from the session itself."""
    c, plan, ep = session.condition, session.plan, session.episode
    frames = {"sent": 0, "shown": 0, "dropped": 0}
    row: dict[str, Any] = {
        "participant_id": session.participant.id,
        "code": session.participant.code,
        "condition": c.name,
        "env": c.env,
        "kinds": list(c.kinds),
        "step_wait_ms": round(c.step_wait * 1000),
        "phase": plan.kind if plan else None,
        "run": plan.number if plan else None,
        "runs": c.runs,
        "episodes": plan.episodes if plan else c.episodes,
        "episode": None,
        "episode_id": None,
        "step": None,
        "running": False,
        "seq": session.seq,
        "step_rate": 0.0,
        "lateness_p99_ms": None,
        "frames": frames,
        "connection": connection_health(session, loop_time),
        "viewers": len(session.viewers),
    }
    if ep is not None:
        screen = ep.screen
        frames.update(sent=screen.sent, shown=screen.shown, dropped=screen.dropped)
        row.update(
            episode=ep.number,
            episode_id=ep.episode_id,
            step=ep.step,
            running=ep.running,
            step_rate=step_rate(step_times(ep), now),
            lateness_p99_ms=episode_lateness(ep)["p99"],
        )
    return row


# -- what the database adds ----------------------------------------------------------------------


def interaction_counts(session: Session, episode_ids: list[int]) -> dict[int, Counter[str]]:
    """Committed interactions per episode: accepted ones by kind (and good / bad), refused."""
    counts: dict[int, Counter[str]] = {}
    if not episode_ids:
        return counts
    query = (
        select(
            Interaction.episode_id,
            Interaction.kind,
            Interaction.value,
            Interaction.accepted,
            func.count(),
        )
        .where(Interaction.episode_id.in_(episode_ids))
        .group_by(Interaction.episode_id, Interaction.kind, Interaction.value, Interaction.accepted)
    )
    for episode_id, kind, value, accepted, n in session.execute(query):
        c = counts.setdefault(episode_id, Counter())
        if not accepted:
            c["refused"] += n
            continue
        c[kind] += n
        if kind == "feedback":
            c["good" if (value or 0) > 0 else "bad"] += n
    return counts


def watched_participants(
    session: Session, participant_ids: list[int], episode_ids: list[int]
) -> tuple[dict[int, dict[str, Any]], dict[int, Counter[str]]]:
    """The participants' study, page and frame totals; the episodes' interaction counts."""
    people: dict[int, dict[str, Any]] = {}
    if participant_ids:
        rows = session.execute(
            select(Participant, Study.slug, Study.name)
            .join(Study, Study.id == Participant.study_id)
            .where(Participant.id.in_(participant_ids))
        )
        for participant, slug, name in rows:
            people[participant.id] = {
                "study": slug,
                "study_name": name,
                "page": {
                    "index": participant.progress,
                    "kind": current_page(participant).kind,
                    "pages": len(participant_pages(participant)),
                },
                "frames_before": {
                    "sent": participant.frames_sent,
                    "shown": participant.frames_shown,
                    "dropped": participant.frames_dropped,
                },
            }
    return people, interaction_counts(session, episode_ids)


async def live_rows(hub: LiveHub | None, db: Any) -> list[dict[str, Any]]:
    """One row per live session of this server: the monitor's table."""
    if hub is None:
        return []
    now, loop_time = hub.clock.now(), asyncio.get_running_loop().time()
    rows = [session_figures(s, now, loop_time) for s in list(hub.sessions.values())]
    people, counts = await db.run(
        watched_participants,
        [r["participant_id"] for r in rows],
        [r["episode_id"] for r in rows if r["episode_id"] is not None],
    )
    for row in rows:
        person = people.get(row["participant_id"], {})
        before = person.pop("frames_before", {"sent": 0, "shown": 0, "dropped": 0})
        row.update({"study": None, "study_name": None, "page": None}, **person)
        # Episodes add their frames to the participant's totals when they end.
        row["frames_total"] = {k: before[k] + row["frames"][k] for k in before}
        c = counts.get(row["episode_id"], Counter())
        row["interactions"] = {k: c[k] for k in ("feedback", "good", "bad", "advice", "veto")}
        row["refused"] = c["refused"]
        pid = row["participant_id"]
        row["links"] = {
            "live": f"/admin/live/{pid}",
            "participant": f"/admin/participants/{pid}",
            "replay": None if row["episode_id"] is None else f"/admin/replay/{row['episode_id']}",
        }
    rows.sort(key=lambda r: (r["study"] or "", r["code"]))
    return rows


def app_hub(app: Any) -> LiveHub | None:
    """The app's live hub (None when the app runs without its lifespan, as in some tests)."""
    return getattr(app.state, "hub", None)


# -- the monitor ---------------------------------------------------------------------------------


@router.get("/api/admin/live")
async def api_live(request: Request, admin: CurrentAdmin, db: DbDep) -> dict[str, Any]:
    """Every live session of this server with its progress and connection health."""
    hub = app_hub(request.app)
    return {
        "t": request.app.state.clock.now(),
        "participants": await live_rows(hub, db),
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


# -- the live view's socket ----------------------------------------------------------------------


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
        ep = None if self.session is None else self.session.episode
        plan = None if self.session is None else self.session.plan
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

    async def run(self, reader: asyncio.Task[str]) -> None:
        """Forward the session's messages until the viewer goes away or sends something."""
        while not reader.done():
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


@router.websocket("/ws/admin/live/{participant_id}")
async def live_socket(websocket: WebSocket, participant_id: int) -> None:
    """Mirror one participant's frames and phase messages to a logged-in researcher."""
    await websocket.accept()
    if await websocket_admin(websocket) is None:
        await websocket.close(CLOSE_POLICY, "log in to the dashboard first")
        return
    hub = app_hub(websocket.app)
    if hub is None:
        await websocket.close(CLOSE_POLICY, "this server runs no live sessions")
        return
    view = LiveView(websocket, hub, participant_id)
    reader = asyncio.create_task(refuse_input(websocket))
    try:
        await view.run(reader)
    except (WebSocketDisconnect, RuntimeError, OSError):
        pass
    finally:
        view.leave()
        if not reader.done():
            reader.cancel()
        elif reader.result() == "sent":
            with contextlib.suppress(Exception):
                await websocket.close(CLOSE_POLICY, "the live view is read-only")
