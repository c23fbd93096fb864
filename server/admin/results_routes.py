"""The results page, its charts and its API."""

from __future__ import annotations

import asyncio
import importlib
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import RedirectResponse, Response
from sqlalchemy.orm import Session

from server.admin.deps import CurrentAdmin
from server.admin.templates import page
from server.analysis.data import study_by_slug
from server.deps import DbDep, SettingsDep
from server.evaluation.queue import retry_failed, study_progress

router = APIRouter(tags=["admin"])

Level = Annotated[float | None, Query(gt=0, lt=1, description="confidence of the curves' bands")]
Alpha = Annotated[float | None, Query(gt=0, lt=1, description="significance level of the tests")]
Pilots = Annotated[bool, Query(description="include the pilot participants (coachable pilot)")]


async def analysis() -> tuple[Any, dict[str, Any]]:
    """``results_for_slug`` and the charts. Their modules (scipy, matplotlib) are imported when
    a researcher first asks for results, in a thread: the server starts without them, and
    neither its event loop nor its database thread waits for the import."""
    results_module = await asyncio.to_thread(importlib.import_module, "server.analysis.results")
    charts_module = await asyncio.to_thread(importlib.import_module, "server.analysis.charts")
    return results_module.results_for_slug, charts_module.CHARTS


async def results(
    db: DbDep,
    settings: SettingsDep,
    slug: str,
    level: float | None,
    alpha: float | None,
    pilots: bool = False,
) -> dict[str, Any]:
    """The study's results at the requested (or configured) levels; 404 for an unknown study."""
    results_for_slug, _ = await analysis()
    found = await db.run(
        results_for_slug,
        slug,
        level or settings.confidence_level,
        alpha or settings.significance_level,
        pilots,
    )
    if found is None:
        raise HTTPException(404, f"no study called {slug!r}")
    return found


@router.get("/api/admin/studies/{slug}/results")
async def api_results(
    slug: str,
    admin: CurrentAdmin,
    db: DbDep,
    settings: SettingsDep,
    level: Level = None,
    alpha: Alpha = None,
    pilots: Pilots = False,
) -> dict[str, Any]:
    """Curves, interactions, evaluations, Wilcoxon tests and questionnaire summaries."""
    return await results(db, settings, slug, level, alpha, pilots)


@router.get("/admin/studies/{slug}/results", include_in_schema=False)
async def results_page(
    slug: str,
    admin: CurrentAdmin,
    db: DbDep,
    settings: SettingsDep,
    level: Level = None,
    alpha: Alpha = None,
    pilots: Pilots = False,
) -> Response:
    """The results page with its charts inline."""
    found = await results(db, settings, slug, level, alpha, pilots)
    _, drawings = await analysis()
    charts = {name: draw(found) for name, draw in drawings.items()}
    return page("results.html", admin=admin, r=found, charts=charts)


@router.get("/admin/studies/{slug}/charts/{name}.svg", include_in_schema=False)
async def chart(
    slug: str,
    name: str,
    admin: CurrentAdmin,
    db: DbDep,
    settings: SettingsDep,
    level: Level = None,
    pilots: Pilots = False,
) -> Response:
    """One chart of the results page as an SVG file (for a paper)."""
    _, drawings = await analysis()
    if name not in drawings:
        raise HTTPException(404, f"no chart called {name!r}; known: {', '.join(drawings)}")
    found = await results(db, settings, slug, level, None, pilots)
    return Response(drawings[name](found), media_type="image/svg+xml")


def progress_for_slug(session: Session, slug: str) -> dict[str, Any] | None:
    """``study_progress`` of the study ``slug``; None if there is none."""
    study = study_by_slug(session, slug)
    return None if study is None else study_progress(session, study.id)


def retry_for_slug(session: Session, slug: str) -> int | None:
    """Queue the study's failed evaluations again; how many (None: no such study)."""
    study = study_by_slug(session, slug)
    return None if study is None else retry_failed(session, study.id)


@router.get("/api/admin/studies/{slug}/evaluations")
async def api_evaluations(slug: str, admin: CurrentAdmin, db: DbDep) -> dict[str, Any]:
    """How far the study's evaluations are: rows per status, episodes played, failures."""
    found = await db.run(progress_for_slug, slug)
    if found is None:
        raise HTTPException(404, f"no study called {slug!r}")
    return found


@router.post("/admin/studies/{slug}/evaluations/retry", include_in_schema=False)
async def retry(slug: str, request: Request, admin: CurrentAdmin, db: DbDep) -> Response:
    """Queue the failed evaluations again and go back to the results."""
    if await db.run(retry_for_slug, slug) is None:
        raise HTTPException(404, f"no study called {slug!r}")
    worker = getattr(request.app.state, "evaluations", None)
    if worker is not None:
        worker.wake()
    return RedirectResponse(f"/admin/studies/{slug}/results", status_code=303)
