"""Changing stored studies from the dashboard: create, edit, clone, open and close."""

from __future__ import annotations

from sqlalchemy.orm import Session

from server.admin.design import spec_of_study, with_is_open
from server.db.models import Study
from server.participants.service import joined_count
from server.studies.service import create_study, get_study
from server.studies.spec import StudySpec


def found(session: Session, slug: str) -> Study:
    """The study ``slug``; LookupError if there is none."""
    study = get_study(session, slug)
    if study is None:
        raise LookupError(f"no study called {slug!r}")
    return study


def replace_study(session: Session, slug: str, spec: StudySpec, source: str | None = None) -> Study:
    """Edit a study nobody has joined yet, ``source`` the file's text as written; ValueError
    once participants have data in it."""
    study = found(session, slug)
    if joined_count(session, study):
        raise ValueError(
            "study: participants have joined, so its conditions are fixed; clone it to change them"
        )
    session.delete(study)
    session.flush()
    return create_study(session, spec, source)


def clone_study(session: Session, slug: str, new_slug: str, new_name: str | None) -> Study:
    """A closed copy of a study under a new link, without its participants."""
    spec = spec_of_study(found(session, slug))
    data = spec.model_dump()
    data.update(slug=new_slug, name=new_name or f"{spec.name} (copy)", is_open=False)
    return create_study(session, StudySpec.model_validate(data))


def set_open(session: Session, slug: str, is_open: bool) -> None:
    """Open the study to new participants or close it; its file as written says so too."""
    study = found(session, slug)
    study.is_open = is_open
    if study.source_toml is not None:
        study.source_toml = with_is_open(study.source_toml, is_open)
