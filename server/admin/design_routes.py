"""The study design pages: new from a template, edit, clone, open/close, TOML in and out."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException
from fastapi.responses import RedirectResponse, Response
from pydantic import ValidationError
from sqlalchemy.orm import Session

from server.admin.deps import CurrentAdmin
from server.admin.design import (
    SpecError,
    error_messages,
    spec_from_toml,
    spec_of_study,
    spec_to_toml,
    templates,
)
from server.admin.design_service import (
    clone_study,
    found,
    joined_count,
    replace_study,
    set_open,
)
from server.admin.templates import page
from server.deps import DbDep, SettingsDep
from server.studies.service import create_study, describe_study

router = APIRouter(tags=["admin"])
TomlForm = Annotated[str, Form()]


def as_written(toml: str) -> str:
    """The study file's text as the researcher wrote it: a form sends a text area's line ends
    as CRLF whatever they were."""
    return toml.replace("\r\n", "\n")


def back_to(slug: str) -> Response:
    """Redirect to a study's design page."""
    return RedirectResponse(f"/admin/studies/{slug}", status_code=303)


@router.get("/admin/studies/new", include_in_schema=False)
async def new_study(admin: CurrentAdmin, template: str = "mountain-car-2") -> Response:
    """The editor, filled with one of the thesis's studies."""
    shipped = templates()
    return page(
        "new.html",
        admin=admin,
        templates=list(shipped),
        chosen=template,
        toml=shipped.get(template, ""),
        errors=[],
    )


@router.post("/admin/studies", include_in_schema=False)
async def create(
    admin: CurrentAdmin, db: DbDep, toml: TomlForm, template: Annotated[str, Form()] = ""
) -> Response:
    """Create a study from TOML, kept as written; the form comes back with messages naming each
    bad field, the file and the chosen template as they were."""
    try:
        spec = spec_from_toml(toml)
        await db.run(create_study, spec, as_written(toml))
    except (SpecError, ValueError) as err:
        messages = err.messages if isinstance(err, SpecError) else [str(err)]
        return page(
            "new.html",
            422,
            admin=admin,
            templates=list(templates()),
            chosen=template,
            toml=toml,
            errors=messages,
        )
    return back_to(spec.slug)


def design_view(session: Session, slug: str, base_url: str) -> tuple[dict[str, Any], str, int]:
    """What the design page shows: the study, its TOML file (as the researcher wrote it, else
    generated from the study) and how many participants joined."""
    study = found(session, slug)
    toml = study.source_toml or spec_to_toml(spec_of_study(study))
    return describe_study(study, base_url), toml, joined_count(session, study)


@router.get("/admin/studies/{slug}", include_in_schema=False)
async def design(
    slug: str, admin: CurrentAdmin, db: DbDep, settings: SettingsDep, saved: bool = False
) -> Response:
    """One study: its conditions, its file, clone, open or close, edit while nobody joined;
    ``saved`` after the file was saved."""
    try:
        study, toml, joined = await db.run(design_view, slug, settings.base_url)
    except LookupError as err:
        raise HTTPException(404, str(err)) from None
    return page(
        "study.html", admin=admin, s=study, toml=toml, joined=joined, errors=[], saved=saved
    )


@router.get("/admin/studies/{slug}/study.toml", include_in_schema=False)
async def download(slug: str, admin: CurrentAdmin, db: DbDep, settings: SettingsDep) -> Response:
    """The study as a TOML file to keep or import elsewhere."""
    try:
        _, toml, _ = await db.run(design_view, slug, settings.base_url)
    except LookupError as err:
        raise HTTPException(404, str(err)) from None
    return Response(
        toml,
        media_type="application/toml",
        headers={"Content-Disposition": f'attachment; filename="{slug}.toml"'},
    )


@router.post("/admin/studies/{slug}/edit", include_in_schema=False)
async def edit(
    slug: str, admin: CurrentAdmin, db: DbDep, settings: SettingsDep, toml: TomlForm
) -> Response:
    """Replace the study by the edited file, kept as written (only while no participant has
    joined)."""
    try:
        spec = spec_from_toml(toml)
        await db.run(replace_study, slug, spec, as_written(toml))
    except LookupError as err:
        raise HTTPException(404, str(err)) from None
    except (SpecError, ValueError) as err:
        messages = err.messages if isinstance(err, SpecError) else [str(err)]
        study, _, joined = await db.run(design_view, slug, settings.base_url)
        return page(
            "study.html", 422, admin=admin, s=study, toml=toml, joined=joined, errors=messages
        )
    return RedirectResponse(f"/admin/studies/{spec.slug}?saved=true", status_code=303)


@router.post("/admin/studies/{slug}/clone", include_in_schema=False)
async def clone(
    slug: str,
    admin: CurrentAdmin,
    db: DbDep,
    new_slug: Annotated[str, Form()],
    new_name: Annotated[str, Form()] = "",
) -> Response:
    """A closed copy under a new link."""
    try:
        await db.run(clone_study, slug, new_slug, new_name or None)
    except LookupError as err:
        raise HTTPException(404, str(err)) from None
    except ValidationError as err:
        raise HTTPException(422, "; ".join(error_messages(err))) from None
    except ValueError as err:
        raise HTTPException(422, str(err)) from None
    return back_to(new_slug)


@router.post("/admin/studies/{slug}/open", include_in_schema=False)
async def open_or_close(
    slug: str, admin: CurrentAdmin, db: DbDep, is_open: Annotated[bool, Form()]
) -> Response:
    """Open the study to new participants or close it."""
    try:
        await db.run(set_open, slug, is_open)
    except LookupError as err:
        raise HTTPException(404, str(err)) from None
    return back_to(slug)
