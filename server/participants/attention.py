"""Attention and engagement on the training page: its events, and each episode's figures.

The page reports when it is hidden or shown (``visibilitychange``), loses or regains focus
(``blur``/``focus``), leaves or enters fullscreen, and spans without any input longer than
``attention_idle_s``, to ``POST /api/participant/attention`` with the browser's time of each.
The live protocol is not used for them: they matter outside a training socket too, and a page
that is hidden is the one whose socket may be gone. Each event is stored with its browser
time, its receive time and its time on the server's clock (mapped with the participant's
latest clock offset, as the live session estimated it; the receive time where there is none),
and credited to the episode running then. Each episode's ``hidden_s``, ``idle_s`` and
``attention_events`` are recomputed from the participant's events whenever one arrives.

In a study with ``pause_when_hidden`` the live session adds its own two kinds
(``store_pause``): ``pause`` when the page said over the live socket that it is hidden and the
steps began to wait, ``resume`` when it was shown again (or went away: the episode then waits
as for any page that is gone), both at the server's receive time; the spans between them are
each episode's ``paused_s``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Request
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.db.models import AttentionEvent, Episode, Participant, Study, TrainingRun
from server.deps import CurrentParticipant, DbDep

AttentionKind = Literal[
    "hidden",
    "visible",
    "blur",
    "focus",
    "fullscreen_exit",
    "fullscreen_enter",
    "idle_start",
    "idle_end",
]
PauseKind = Literal["pause", "resume"]
"""What the live session stores of a study with ``pause_when_hidden``."""
SPANS = {
    "hidden": ("hidden", "visible"),
    "idle": ("idle_start", "idle_end"),
    "paused": ("pause", "resume"),
}
"""The spans an episode's seconds count: what opens and what closes each."""

router = APIRouter(tags=["participants"])
"""Included by ``server.participants.routes`` under ``/api``."""


class Signal(BaseModel):
    """One attention event as the page reports it."""

    model_config = ConfigDict(extra="forbid", strict=True)

    kind: AttentionKind
    t: Annotated[float, Field(ge=0, le=1e14, allow_inf_nan=False)]
    """Browser clock, ms since the epoch (``performance.timeOrigin + event.timeStamp``)."""


class Report(BaseModel):
    """The events a page sends at once (it batches what happened while a request was out)."""

    model_config = ConfigDict(extra="forbid")

    events: Annotated[list[Signal], Field(min_length=1, max_length=100)]


def _offset(session: Session, participant_id: int) -> float | None:
    """The participant's latest clock offset (browser minus server, seconds), if any."""
    return session.scalar(
        select(TrainingRun.clock_offset)
        .where(TrainingRun.participant_id == participant_id, TrainingRun.clock_offset.is_not(None))
        .order_by(TrainingRun.id.desc())
        .limit(1)
    )


def _episodes(session: Session, participant_id: int) -> list[Episode]:
    runs = select(TrainingRun.id).where(TrainingRun.participant_id == participant_id)
    query = select(Episode).where(Episode.run_id.in_(runs), Episode.t_started.is_not(None))
    return list(session.scalars(query.order_by(Episode.t_started)))


def episode_at(episodes: list[Episode], t: float) -> Episode | None:
    """The episode running at server time ``t`` (the latest one that started before it)."""
    found = None
    for episode in episodes:
        if episode.t_started <= t and (episode.t_ended is None or t <= episode.t_ended):
            found = episode
    return found


def spans(events: list[AttentionEvent], kind: str, now: float) -> list[tuple[float, float]]:
    """The ``kind`` spans (``hidden`` or ``idle``) the events open and close, in server time;
    one still open ends ``now``."""
    opens, closes = SPANS[kind]
    found, start = [], None
    for event in sorted(events, key=lambda e: e.t_server):
        if event.kind == opens and start is None:
            start = event.t_server
        elif event.kind == closes and start is not None:
            found.append((start, event.t_server))
            start = None
    if start is not None:
        found.append((start, max(start, now)))
    return found


def overlap(spans_: list[tuple[float, float]], start: float, end: float) -> float:
    """Seconds of ``spans_`` within [start, end]."""
    return sum(max(0.0, min(b, end) - max(a, start)) for a, b in spans_)


def recompute(session: Session, participant_id: int, now: float) -> None:
    """Each episode's hidden and idle seconds and event count, from all the participant's
    events (a span may begin in one report and end in the next)."""
    events = list(
        session.scalars(
            select(AttentionEvent).where(AttentionEvent.participant_id == participant_id)
        )
    )
    hidden, idle = spans(events, "hidden", now), spans(events, "idle", now)
    paused = spans(events, "paused", now)
    for episode in _episodes(session, participant_id):
        end = episode.t_ended if episode.t_ended is not None else now
        episode.hidden_s = overlap(hidden, episode.t_started, end)
        episode.idle_s = overlap(idle, episode.t_started, end)
        episode.paused_s = overlap(paused, episode.t_started, end)
        episode.attention_events = sum(e.episode_id == episode.id for e in events)


def store_report(session: Session, participant_id: int, report: Report, received: float) -> int:
    """Store the report's events, credited to their episodes; how many were stored."""
    offset = _offset(session, participant_id)
    episodes = _episodes(session, participant_id)
    for signal in report.events:
        browser = signal.t / 1000.0
        t_server = received if offset is None else browser - offset
        episode = episode_at(episodes, t_server)
        session.add(
            AttentionEvent(
                participant_id=participant_id,
                episode_id=None if episode is None else episode.id,
                kind=signal.kind,
                t_browser=browser,
                t_server=t_server,
                t_received=received,
                clock_offset=offset,
            )
        )
    session.flush()
    recompute(session, participant_id, received)
    return len(report.events)


def store_pause(
    session: Session, participant_id: int, kind: PauseKind, t_browser: float, received: float
) -> None:
    """Store a pause of the live session for a hidden page, or its end, at ``received`` (the
    server's clock: when the steps began to wait, or went on), credited to its episode."""
    episode = episode_at(_episodes(session, participant_id), received)
    session.add(
        AttentionEvent(
            participant_id=participant_id,
            episode_id=None if episode is None else episode.id,
            kind=kind,
            t_browser=t_browser,
            t_server=received,
            t_received=received,
            clock_offset=None,
        )
    )
    session.flush()
    recompute(session, participant_id, received)


def page_settings(session: Session, participant_id: int, idle_s: float) -> dict[str, Any]:
    """What the training page's attention watch needs: the idle limit, the fullscreen ask."""
    participant = session.get(Participant, participant_id)
    study = session.get(Study, participant.study_id)
    return {"idle_s": idle_s, "fullscreen": bool(study.fullscreen)}


@router.get("/participant/attention")
async def attention_settings(
    request: Request, participant: CurrentParticipant, db: DbDep
) -> dict[str, Any]:
    """The idle limit (s) and whether the study asks for fullscreen before training."""
    idle_s = request.app.state.settings.attention_idle_s
    return await db.run(page_settings, participant.id, idle_s)


@router.post("/participant/attention")
async def report_attention(
    body: Report, request: Request, participant: CurrentParticipant, db: DbDep
) -> dict[str, Any]:
    """Store the page's attention events with the server's receive time; how many."""
    received = request.app.state.clock.now()
    return {"stored": await db.run(store_report, participant.id, body, received)}
