"""The study's data as a zip from the dashboard: tidy tables, or Minari datasets."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response

from server.admin.deps import CurrentAdmin
from server.deps import DbDep, SettingsDep
from server.export.minari import MinariUnavailable, minari_format, minari_zip
from server.export.tables import export_zip, tables_for_slug

router = APIRouter(tags=["admin"])


def attachment(data: bytes, filename: str) -> Response:
    """A zip the browser saves as ``filename``."""
    return Response(
        data,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


@router.get("/admin/studies/{slug}/export.zip", include_in_schema=False)
async def export(slug: str, admin: CurrentAdmin, db: DbDep) -> Response:
    """Participants, answers, runs, episodes, steps, interactions and evaluations (CSV + JSON)."""
    tables = await db.run(tables_for_slug, slug)
    if tables is None:
        raise HTTPException(404, f"no study called {slug!r}")
    return attachment(export_zip(slug, tables), f"{slug}.zip")


@router.get("/admin/studies/{slug}/minari.zip", include_in_schema=False)
async def export_minari(slug: str, admin: CurrentAdmin, settings: SettingsDep) -> Response:
    """The trajectories as one Minari dataset per condition, for offline RL."""
    try:
        minari_format()
        data = await asyncio.to_thread(minari_zip, settings.url, slug)
    except MinariUnavailable as err:
        raise HTTPException(503, str(err)) from None
    except LookupError as err:
        raise HTTPException(404, str(err)) from None
    return attachment(data, f"{slug}-minari.zip")
