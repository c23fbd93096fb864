"""The results page, its charts and its API."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import Response

from server.admin.deps import CurrentAdmin
from server.admin.templates import page
from server.analysis.charts import CHARTS
from server.analysis.results import results_for_slug
from server.deps import DbDep, SettingsDep

router = APIRouter(tags=["admin"])

Level = Annotated[float | None, Query(gt=0, lt=1, description="confidence of the curves' bands")]
Alpha = Annotated[float | None, Query(gt=0, lt=1, description="significance level of the tests")]


async def results(
    db: DbDep, settings: SettingsDep, slug: str, level: float | None, alpha: float | None
) -> dict[str, Any]:
    """The study's results at the requested (or configured) levels; 404 for an unknown study."""
    found = await db.run(
        results_for_slug,
        slug,
        level or settings.confidence_level,
        alpha or settings.significance_level,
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
) -> dict[str, Any]:
    """Curves, interactions, evaluations, Wilcoxon tests and questionnaire summaries."""
    return await results(db, settings, slug, level, alpha)


@router.get("/admin/studies/{slug}/results", include_in_schema=False)
async def results_page(
    slug: str,
    admin: CurrentAdmin,
    db: DbDep,
    settings: SettingsDep,
    level: Level = None,
    alpha: Alpha = None,
) -> Response:
    """The results page with its charts inline."""
    found = await results(db, settings, slug, level, alpha)
    charts = {name: draw(found) for name, draw in CHARTS.items()}
    return page("results.html", admin=admin, r=found, charts=charts)


@router.get("/admin/studies/{slug}/charts/{name}.svg", include_in_schema=False)
async def chart(
    slug: str,
    name: str,
    admin: CurrentAdmin,
    db: DbDep,
    settings: SettingsDep,
    level: Level = None,
) -> Response:
    """One chart of the results page as an SVG file (for a paper)."""
    if name not in CHARTS:
        raise HTTPException(404, f"no chart called {name!r}; known: {', '.join(CHARTS)}")
    found = await results(db, settings, slug, level, None)
    return Response(CHARTS[name](found), media_type="image/svg+xml")
