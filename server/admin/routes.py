"""The dashboard's routes: ``/admin`` pages and the ``/api/admin`` API, all behind a login."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from fastapi.responses import Response
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.admin import (
    auth_routes,
    design_routes,
    export_routes,
    monitor_routes,
    replay_routes,
    results_routes,
    withdrawal_routes,
)
from server.admin.deps import CurrentAdmin
from server.admin.templates import page
from server.db.models import Participant
from server.deps import DbDep, SettingsDep
from server.pilot import routes as pilot_routes
from server.studies.service import describe_study, list_studies

router = APIRouter()
router.include_router(auth_routes.router)
router.include_router(results_routes.router)
router.include_router(export_routes.router)
router.include_router(design_routes.router)
router.include_router(monitor_routes.router)
router.include_router(replay_routes.router)
router.include_router(withdrawal_routes.router)
router.include_router(pilot_routes.router)

overview = APIRouter(tags=["admin"])


def study_overview(session: Session, base_url: str) -> list[dict[str, Any]]:
    """Every study with its link and how many participants joined and finished."""
    rows = []
    for study in list_studies(session):
        joined, finished = session.execute(
            select(func.count(Participant.id), func.count(Participant.finished_at)).where(
                Participant.study_id == study.id
            )
        ).one()
        rows.append(
            {**describe_study(study, base_url), "participants": joined, "finished": finished}
        )
    return rows


@overview.get("/api/admin/studies")
async def api_studies(
    admin: CurrentAdmin, db: DbDep, settings: SettingsDep
) -> list[dict[str, Any]]:
    """Every study, open or closed, with participant counts."""
    return await db.run(study_overview, settings.base_url)


@overview.get("/admin", include_in_schema=False)
async def dashboard(admin: CurrentAdmin, db: DbDep, settings: SettingsDep) -> Response:
    """The dashboard's first page: the studies."""
    return page("index.html", admin=admin, studies=await db.run(study_overview, settings.base_url))


router.include_router(overview)
