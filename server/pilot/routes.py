"""The dashboard's pilot: "Pilot with N simulated participants" in the background, its
progress, and the deletion of a study's pilot participants in one action."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import RedirectResponse, Response

from server.admin.deps import CurrentAdmin
from server.admin.templates import page
from server.deps import DbDep
from server.live.presence import internal_address
from server.pilot.runner import PilotProgress, PilotTarget, run_pilot
from server.pilot.service import (
    MAX_SPEED,
    check_pilotable,
    delete_pilots,
    pilot_counts,
    pilot_ids,
    set_pilot_speed,
)
from server.pilot.teachers import TEACHERS

router = APIRouter(tags=["admin"])
MAX_PILOTS = 50
"""The most simulated participants one dashboard pilot starts."""


def pilots_of(app: Any) -> dict[str, tuple[PilotProgress, asyncio.Task[Any]]]:
    """The pilots this process runs or ran, by study."""
    if not hasattr(app.state, "pilots"):
        app.state.pilots = {}
    return app.state.pilots


async def _counts(db: Any, slug: str) -> dict[str, int]:
    try:
        return await db.run(pilot_counts, slug)
    except LookupError as err:
        raise HTTPException(404, str(err)) from None


def _progress(request: Request, slug: str) -> dict[str, Any] | None:
    running = pilots_of(request.app).get(slug)
    return None if running is None else running[0].as_dict()


@router.get("/api/admin/studies/{slug}/pilots")
async def api_pilots(slug: str, request: Request, admin: CurrentAdmin, db: DbDep) -> dict[str, Any]:
    """The study's pilot participants and the progress of this process's latest pilot."""
    return {**await _counts(db, slug), "progress": _progress(request, slug)}


@router.get("/admin/studies/{slug}/pilots", include_in_schema=False)
async def pilots_page(slug: str, request: Request, admin: CurrentAdmin, db: DbDep) -> Response:
    """The pilot page: start a pilot, watch its progress, delete the pilot participants."""
    counts = await _counts(db, slug)
    return page(
        "pilots.html",
        admin=admin,
        slug=slug,
        counts=counts,
        progress=_progress(request, slug),
        teachers=TEACHERS,
        max_pilots=MAX_PILOTS,
        max_speed=MAX_SPEED,
    )


@router.post("/admin/studies/{slug}/pilots", include_in_schema=False)
async def start_pilot(
    slug: str,
    request: Request,
    admin: CurrentAdmin,
    db: DbDep,
    participants: Annotated[int, Form(ge=1, le=MAX_PILOTS)],
    teacher: Annotated[str, Form()] = "oracle",
    speed: Annotated[float, Form(gt=0, le=MAX_SPEED)] = 1.0,
) -> Response:
    """Start a pilot with N simulated participants in the background; 409 while one runs."""
    if teacher not in TEACHERS:
        raise HTTPException(422, f"teacher: one of {', '.join(TEACHERS)}")
    await _counts(db, slug)
    try:
        await db.run(check_pilotable, slug)
    except ValueError as err:
        raise HTTPException(422, str(err)) from None
    pilots = pilots_of(request.app)
    if slug in pilots and not pilots[slug][0].done:
        raise HTTPException(409, "a pilot of this study is running; wait for it to end")
    await db.run(set_pilot_speed, slug, speed)
    progress = PilotProgress(slug, participants, teacher, speed)
    target = PilotTarget(internal_address(request.app.state.settings), db.run)
    task = asyncio.create_task(run_pilot(target, progress))
    pilots[slug] = (progress, task)
    return RedirectResponse(f"/admin/studies/{slug}/pilots", status_code=303)


@router.post("/admin/studies/{slug}/pilots/delete", include_in_schema=False)
async def delete(slug: str, request: Request, admin: CurrentAdmin, db: DbDep) -> Response:
    """Delete every pilot participant of the study with all their data; 409 while a pilot
    runs or one of them trains."""
    from server.admin.withdrawal_routes import training_now

    await _counts(db, slug)
    running = pilots_of(request.app).get(slug)
    if running is not None and not running[0].done:
        raise HTTPException(409, "a pilot of this study is running; wait for it to end")
    for participant_id in await db.run(pilot_ids, slug):
        if await training_now(request, db, participant_id):
            raise HTTPException(409, "a pilot participant is training right now")
    await db.run(delete_pilots, slug)
    await db.run_checkpoint()
    return RedirectResponse(f"/admin/studies/{slug}/pilots", status_code=303)
