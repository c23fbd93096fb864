"""HTTP routes of studies: what a study link shows before anyone joins."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

from server.deps import DbDep, SettingsDep
from server.studies.service import describe_study, get_study, list_studies

router = APIRouter(prefix="/api/studies", tags=["studies"])


@router.get("")
async def studies(db: DbDep, settings: SettingsDep) -> list[dict[str, Any]]:
    """Every open study with its participant link."""
    found = await db.run(list_studies)
    return [describe_study(s, settings.base_url) for s in found if s.is_open]


@router.get("/{slug}")
async def study(slug: str, db: DbDep, settings: SettingsDep) -> dict[str, Any]:
    """One study and its conditions."""
    found = await db.run(get_study, slug)
    if found is None:
        raise HTTPException(404, f"no study called {slug!r}")
    return describe_study(found, settings.base_url)
