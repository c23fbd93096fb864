"""Recorded episodes: the participants' runs and episodes, and the replay of any episode."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import Response
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.admin.deps import CurrentAdmin
from server.admin.replay import (
    Recording,
    Replay,
    Replays,
    frame_starts,
    load_recording,
    timeline,
)
from server.admin.replay_queries import episode_queries
from server.admin.templates import page
from server.admin.withdrawal import held_data
from server.db.models import Condition, Episode, Participant, Study, TrainingRun
from server.deps import DbDep
from server.participants.service import current_page

router = APIRouter(tags=["admin"])

LISTED = 500
"""Participants the list shows at most, the newest first."""


# -- participants --------------------------------------------------------------------------------


def participant_list(session: Session, slug: str | None) -> list[dict[str, Any]]:
    """The newest participants (of one study, or of all) with their page and runs."""
    runs = (
        select(TrainingRun.participant_id, func.count(TrainingRun.id).label("runs"))
        .group_by(TrainingRun.participant_id)
        .subquery()
    )
    query = (
        select(Participant, Study.slug, runs.c.runs)
        .join(Study, Study.id == Participant.study_id)
        .outerjoin(runs, runs.c.participant_id == Participant.id)
        .order_by(Participant.id.desc())
        .limit(LISTED)
    )
    if slug is not None:
        query = query.where(Study.slug == slug)
    return [
        {
            "id": p.id,
            "code": p.code,
            "study": study,
            "page": current_page(p).kind,
            "progress": p.progress,
            "created_at": p.created_at.isoformat(timespec="seconds"),
            "finished_at": p.finished_at.isoformat(timespec="seconds") if p.finished_at else None,
            "runs": n or 0,
            "pilot": p.pilot,
        }
        for p, study, n in session.execute(query)
    ]


def participant_record(session: Session, participant_id: int) -> dict[str, Any] | None:
    """One participant with every run and episode (None: no such participant)."""
    row = session.execute(
        select(Participant, Study.slug, Study.name)
        .join(Study, Study.id == Participant.study_id)
        .where(Participant.id == participant_id)
    ).first()
    if row is None:
        return None
    participant, slug, name = row
    runs = session.execute(
        select(TrainingRun, Condition.name, Condition.env)
        .join(Condition, Condition.id == TrainingRun.condition_id)
        .where(TrainingRun.participant_id == participant_id)
        .order_by(TrainingRun.id)
    ).all()
    episodes: dict[int, list[Episode]] = {run.id: [] for run, _, _ in runs}
    for episode in session.scalars(
        select(Episode).where(Episode.run_id.in_(list(episodes))).order_by(Episode.index)
    ):
        episodes[episode.run_id].append(episode)
    return {
        "id": participant.id,
        "code": participant.code,
        "study": slug,
        "study_name": name,
        "external_id": participant.external_id,
        "language": participant.language,
        "page": current_page(participant).kind,
        "progress": participant.progress,
        "created_at": participant.created_at.isoformat(timespec="seconds"),
        "finished_at": participant.finished_at.isoformat(timespec="seconds")
        if participant.finished_at
        else None,
        "frames": {
            "sent": participant.frames_sent,
            "shown": participant.frames_shown,
            "dropped": participant.frames_dropped,
        },
        "check": participant.pre_check,
        "runs": [
            {
                "id": run.id,
                "condition": condition,
                "env": env,
                "kind": run.kind,
                "number": run.number,
                "status": run.status,
                "episodes_done": run.episodes_done,
                "seed": run.seed,
                "rtt_min_ms": None if run.rtt_min is None else run.rtt_min * 1000.0,
                "clock_offset_ms": None if run.clock_offset is None else run.clock_offset * 1000.0,
                "clock_drift_ppm": run.clock_drift_ppm,
                "episodes": [episode_row(e) for e in episodes[run.id]],
            }
            for run, condition, env in runs
        ],
    }


def episode_row(e: Episode) -> dict[str, Any]:
    """An episode as the participant page lists it, with its replay's address."""
    return {
        "id": e.id,
        "index": e.index,
        "number": e.number,
        "outcome": e.outcome,
        "return": e.ret,
        "steps": e.steps,
        "success": e.success,
        "counted": e.counted,
        "feedback": e.feedback,
        "advice": e.advice,
        "vetoes": e.vetoes,
        "refused": e.refused,
        "pauses": e.pauses,
        "frames_sent": e.frames_sent,
        "frames_dropped": e.frames_dropped,
        "lateness_p99_ms": e.lateness_p99,
        "replay": f"/admin/replay/{e.id}",
    }


async def found_participant(db: Any, participant_id: int) -> dict[str, Any]:
    """The participant's record; 404 if there is none."""
    record = await db.run(participant_record, participant_id)
    if record is None:
        raise HTTPException(404, f"no participant {participant_id}")
    return record


@router.get("/admin/participants", include_in_schema=False)
async def participants_page(
    admin: CurrentAdmin,
    db: DbDep,
    study: Annotated[str | None, Query()] = None,
    withdrawn: Annotated[str | None, Query(max_length=16)] = None,
) -> Response:
    """The participants, newest first, each linked to their runs and episodes (``withdrawn``:
    a participant's data was just deleted; the URL names no code, since access logs keep it)."""
    rows = await db.run(participant_list, study)
    return page(
        "participants.html",
        admin=admin,
        participants=rows,
        study=study,
        shown=LISTED,
        withdrawn=withdrawn,
    )


@router.get("/api/admin/participants/{participant_id}")
async def api_participant(participant_id: int, admin: CurrentAdmin, db: DbDep) -> dict[str, Any]:
    """One participant's runs and episodes, with the replay of each episode."""
    return await found_participant(db, participant_id)


@router.get("/admin/participants/{participant_id}", include_in_schema=False)
async def participant_page(participant_id: int, admin: CurrentAdmin, db: DbDep) -> Response:
    """One participant's runs and episodes, each episode linked to its replay."""
    record = await found_participant(db, participant_id)
    held = await db.run(held_data, participant_id)
    return page("participant.html", admin=admin, p=record, held=held, error=None)


# -- replays -------------------------------------------------------------------------------------


def app_replays(request: Request) -> Replays:
    """The app's kept replays (one set per server process)."""
    replays = getattr(request.app.state, "replays", None)
    if replays is None:
        replays = request.app.state.replays = Replays()
    return replays


async def recording_of(db: Any, episode_id: int) -> Recording:
    """The stored episode; 404 if there is none."""
    recording = await db.run(load_recording, episode_id)
    if recording is None:
        raise HTTPException(404, f"no episode {episode_id}")
    return recording


async def fresh_replay(request: Request, recording: Recording) -> Replay:
    """The replay of ``recording``: the kept one if its steps are the same, else a new one."""
    replays = app_replays(request)
    replay = replays.get(recording.episode_id)
    if replay is None or not replay.matches(recording):
        # Re-executing the episode is CPU work: off the event loop the live sessions share.
        replay = replays.keep(await asyncio.to_thread(Replay, recording))
    return replay


@router.get("/api/admin/episodes/{episode_id}/timeline")
async def api_timeline(
    episode_id: int, request: Request, admin: CurrentAdmin, db: DbDep
) -> dict[str, Any]:
    """The episode's steps, frames, interactions and preference queries (at their corrected
    times) for its replay."""
    recording = await recording_of(db, episode_id)
    data = timeline(recording, await fresh_replay(request, recording))
    t0 = frame_starts(recording)[0]
    data["queries"] = await db.run(episode_queries, episode_id, t0)
    return data


@router.get("/api/admin/episodes/{episode_id}/frames/{k}.png")
async def api_frame(
    episode_id: int, k: int, request: Request, admin: CurrentAdmin, db: DbDep
) -> Response:
    """Frame ``k`` of the episode re-rendered: step k's state with its planned action drawn."""
    replay = app_replays(request).get(episode_id)
    if replay is None:
        replay = await fresh_replay(request, await recording_of(db, episode_id))
    if not 0 <= k < replay.frames:
        raise HTTPException(404, f"the episode has frames 0 to {replay.frames - 1}, not {k}")
    if k >= replay.playable:
        raise HTTPException(409, f"the replay is not exact here: {replay.divergence.reason}")
    data = await asyncio.to_thread(replay.frame_png, k)
    # A finished episode's frames never change; a running one's last frame does.
    cache = "private, max-age=3600" if replay.recording.finished else "no-store"
    return Response(data, media_type="image/png", headers={"Cache-Control": cache})


@router.get("/admin/replay/{episode_id}", include_in_schema=False)
async def replay_page(episode_id: int, admin: CurrentAdmin, db: DbDep) -> Response:
    """The replay player of one episode; its script loads the timeline and the frames."""
    recording = await recording_of(db, episode_id)
    return page("replay.html", admin=admin, r=recording)
