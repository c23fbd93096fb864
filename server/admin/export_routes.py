"""The study's data as a zip from the dashboard."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response

from server.admin.deps import CurrentAdmin
from server.deps import DbDep
from server.export.tables import export_zip, tables_for_slug

router = APIRouter(tags=["admin"])


@router.get("/admin/studies/{slug}/export.zip", include_in_schema=False)
async def export(slug: str, admin: CurrentAdmin, db: DbDep) -> Response:
    """Participants, answers, runs, episodes, steps, interactions and evaluations (CSV + JSON)."""
    tables = await db.run(tables_for_slug, slug)
    if tables is None:
        raise HTTPException(404, f"no study called {slug!r}")
    return Response(
        export_zip(slug, tables),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{slug}.zip"'},
    )
