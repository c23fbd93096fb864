"""Studies in the database: create, find, describe."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from envs import EnvSpec, resolve_env, study_info
from server.db.models import Condition, Study
from server.studies.demo import DEMO_STUDY
from server.studies.spec import StudySpec, interaction_kinds


def create_study(session: Session, spec: StudySpec, source: str | None = None) -> Study:
    """Store a validated study with its conditions, and ``source``, the study file's text it
    was read from, to show as written; ValueError if the slug is taken."""
    if session.scalar(select(Study.id).where(Study.slug == spec.slug)) is not None:
        raise ValueError(f"slug: a study called {spec.slug!r} exists already")
    study = Study(
        slug=spec.slug,
        name=spec.name,
        languages=list(spec.languages),
        condition_order=spec.condition_order,
        is_open=spec.is_open,
        source_toml=source,
        **study_options(spec),
    )
    for position, condition in enumerate(spec.conditions):
        study.conditions.append(Condition(position=position, **condition.resolved()))
    session.add(study)
    session.flush()
    return study


def study_options(spec: StudySpec) -> dict[str, Any]:
    """The study's columns beyond name, languages and order: titles, texts, forms, cap,
    evaluation."""
    texts = spec.description if isinstance(spec.description, dict) else None
    return {
        "title": spec.title,
        "description": "" if texts is not None else spec.description,
        "description_texts": texts,
        "participant_cap": spec.participant_cap,
        "consent": spec.consent,
        "questionnaires": {
            name: form if isinstance(form, str) else form.model_dump(exclude_none=True)
            for name, form in spec.questionnaires.items()
        },
        "completion_code": spec.completion_code,
        "redirect_url": spec.redirect_url,
        "url_parameters": list(spec.url_parameters),
        "screen_out_code": spec.screen_out_code,
        "screen_out_url": spec.screen_out_url,
        "fullscreen": spec.fullscreen,
        "pause_when_hidden": spec.pause_when_hidden,
        "pre_check": spec.check.model_dump(exclude={"enabled"}) if spec.check.enabled else None,
        "evaluation_episodes": spec.evaluation.episodes,
        "evaluation_model": spec.evaluation.model,
    }


def seed_demo(session: Session) -> Study | None:
    """Create the demo study when the database holds no study yet."""
    if session.scalar(select(func.count(Study.id))):
        return None
    return create_study(session, DEMO_STUDY)


def get_study(session: Session, slug: str) -> Study | None:
    """The study with link ``slug``, conditions loaded."""
    return session.scalar(
        select(Study).where(Study.slug == slug).options(selectinload(Study.conditions))
    )


def list_studies(session: Session) -> list[Study]:
    """Every study, conditions loaded, oldest first."""
    query = select(Study).options(selectinload(Study.conditions)).order_by(Study.id)
    return list(session.scalars(query))


def condition_env(condition: Condition) -> EnvSpec:
    """The env reference of a condition's row: its env with the file's env_kwargs and
    env_study (checked when the study was stored)."""
    return resolve_env(condition.env, condition.env_kwargs or {}, condition.env_study or {})


def condition_oracle(condition: Condition) -> tuple[str, list[list[float]] | None] | None:
    """Who teaches a condition's simulated participants: the oracle its study file names (with
    its ``oracle_actions``), else the env's own; None when the env has none."""
    from envs.teachers import ORACLES

    if condition.oracle is not None:
        return condition.oracle, condition.oracle_actions
    return (condition.env, None) if condition.env in ORACLES else None


def condition_veto(condition: Condition) -> bool:
    """Whether a participant may veto steps in ``condition``: as its study file says, else as
    its env does."""
    veto = study_info(condition_env(condition)).veto if condition.veto is None else condition.veto
    return bool(veto)


def condition_kinds(condition: Condition) -> tuple[str, ...]:
    """The events a participant may send in ``condition``, the veto included where allowed."""
    veto = ("veto",) if condition_veto(condition) else ()
    return interaction_kinds(condition.interaction) + veto


def describe_condition(condition: Condition) -> dict[str, Any]:
    """A condition as the API shows it."""
    return {
        "position": condition.position,
        "name": condition.name,
        "env": condition.env,
        "env_kwargs": condition.env_kwargs or {},
        "env_study": condition.env_study or {},
        "algorithm": condition.algorithm,
        "hyperparameters": condition.hyperparameters,
        "interaction": condition.interaction,
        "kinds": list(condition_kinds(condition)),
        "step_wait_ms": condition.step_wait_ms,
        "interaction_limit": condition.interaction_limit,
        "episodes_per_run": condition.episodes_per_run,
        "runs": condition.runs,
        "familiarization": condition.familiarization,
        "resettable": condition.resettable,
        "stoppable": condition.stoppable,
        "countdown_s": condition.countdown_s,
        "playout": condition.playout,
        "playout_max_ms": condition.playout_max_ms,
    }


def condition_playout_ms(condition: Condition) -> int | None:
    """The most the training page's playout buffer delays a frame of ``condition``, ms (one step
    wait unless the study says); None: the buffer is off, frames are painted as they come."""
    if condition.playout == "off":
        return None
    return condition.step_wait_ms if condition.playout_max_ms is None else condition.playout_max_ms


def describe_study(study: Study, base_url: str) -> dict[str, Any]:
    """A study as the API shows it, with its participant link."""
    return {
        "slug": study.slug,
        "name": study.name,
        "title": study.title,
        "description": study_description(study),
        "languages": study.languages,
        "condition_order": study.condition_order,
        "open": study.is_open,
        "participant_cap": study.participant_cap,
        "completion_code": study.completion_code,
        "redirect_url": study.redirect_url,
        "url_parameters": study.url_parameters or [],
        "screen_out_code": study.screen_out_code,
        "screen_out_url": study.screen_out_url,
        "fullscreen": study.fullscreen,
        "pause_when_hidden": study.pause_when_hidden,
        "check": study.pre_check,
        "evaluation": {"episodes": study.evaluation_episodes, "model": study.evaluation_model},
        "link": study_link(study, base_url),
        "conditions": [describe_condition(c) for c in study.conditions],
    }


def study_description(study: Study) -> str | dict[str, str]:
    """The study file's ``description``: per language, or the researcher's plain note."""
    return study.description_texts or study.description


def study_link(study: Study, base_url: str) -> str:
    """The link participants open."""
    return f"{base_url}/s/{study.slug}"
