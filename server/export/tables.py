"""A study's tables as tidy rows, written as CSV and JSON files or one zip."""

from __future__ import annotations

import csv
import io
import json
import zipfile
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy import Select, select
from sqlalchemy.orm import Session

from server.db.models import (
    AttentionEvent,
    Condition,
    Episode,
    Evaluation,
    Interaction,
    Participant,
    PreferenceQuery,
    QuestionnaireResponse,
    Step,
    Study,
    TrainingRun,
    UTCDateTime,
)
from server.evaluation.queue import FIRST_SEED
from server.participants.check import CHECK_COLUMNS, check_rows
from server.studies.service import condition_env

Row = dict[str, Any]
SECRET = {"token"}
"""Columns never exported: the participant's token (its hash, since migration 0006)."""
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
"""What makes a spreadsheet read a CSV cell as a formula (OWASP's "CSV injection")."""


TIME_SUFFIX = "_unix"
"""Every point in time of the export is seconds since the Unix epoch (UTC), a float at full
precision, in a column named ``<column>_unix``: the database's wall-clock datetimes
(``created_at``, ``started_at``, ...) converted, its epoch floats (``t_sent``, ``t_server``, ...)
as stored. One convention for every table, and sub-millisecond differences stay exact enough
for latency analysis (a double holds today's epoch seconds to a fraction of a microsecond)."""


def columns(model: Any) -> list[Any]:
    """The model's columns, secrets left out."""
    return [c for c in model.__table__.columns if c.name not in SECRET]


def is_time(column: Any) -> bool:
    """Whether ``column`` holds a point in time: a datetime, or epoch seconds named ``t_...``."""
    return isinstance(column.type, UTCDateTime) or column.name.startswith("t_")


def exported_name(column: Any) -> str:
    """A column's name in the export: a point in time carries ``TIME_SUFFIX``."""
    return column.name + TIME_SUFFIX if is_time(column) else column.name


def unix_seconds(value: Any) -> Any:
    """A time as seconds since the Unix epoch; any other value as it is."""
    return value.timestamp() if isinstance(value, datetime) else value


def rows(session: Session, model: Any, query: Callable[[Select[Any]], Select[Any]]) -> list[Row]:
    """Every row of ``model`` that ``query`` keeps, as plain values, ordered by id; times in
    Unix seconds under their ``_unix`` names (``TIME_SUFFIX``)."""
    cols = columns(model)
    names = [exported_name(c) for c in cols]
    statement = query(select(*cols)).order_by(model.__table__.c.id)
    return [
        {name: unix_seconds(value) for name, value in zip(names, r, strict=True)}
        for r in session.execute(statement)
    ]


ANSWER_COLUMNS = [
    "response_id",
    "participant_id",
    "questionnaire",
    "page",
    "condition_id",
    "question",
    "answer",
]
ACTION_COLUMNS = ["condition_id", "action", "name", "label", "continuous"]
"""The actions of each condition: the index the steps and interactions store, its name and
English label, and for a discretised continuous action space the value it executes (a list,
one number per dimension; empty for discrete actions)."""
EVALUATION_EPISODE_COLUMNS = [
    "evaluation_id",
    "run_id",
    "model",
    "episode",
    "seed",
    "return",
    "success",
]


def answer_rows(responses: list[Row]) -> list[Row]:
    """One row per answered question (the tidy form of the questionnaire responses)."""
    tidy = []
    for r in responses:
        for question, answer in r["answers"].items():
            values = (r["id"], r["participant_id"], r["name"], r["page"], r["condition_id"])
            tidy.append(dict(zip(ANSWER_COLUMNS, (*values, question, answer), strict=True)))
    return tidy


def evaluation_episode_rows(evaluations: list[Row]) -> list[Row]:
    """One row per evaluation episode played (the tidy form of the evaluations' returns)."""
    return [
        dict(
            zip(
                EVALUATION_EPISODE_COLUMNS,
                (e["id"], e["run_id"], e["model"], i + 1, FIRST_SEED + i, ret, success),
                strict=True,
            )
        )
        for e in evaluations
        for i, (ret, success) in enumerate(zip(e["returns"], e["successes"], strict=False))
    ]


def action_rows(conditions: list[Condition]) -> list[Row]:
    """One row per action of each condition (``ACTION_COLUMNS``)."""
    tidy = []
    for c in conditions:
        info = condition_env(c).study
        values = info.action_values
        for i, action in enumerate(info.actions):
            continuous = None if values is None else list(values[i])
            row = (c.id, i, action.name, action.label.get("en", action.name), continuous)
            tidy.append(dict(zip(ACTION_COLUMNS, row, strict=True)))
    return tidy


TABLE_MODELS: dict[str, Any] = {
    "studies": Study,
    "conditions": Condition,
    "participants": Participant,
    "questionnaire_responses": QuestionnaireResponse,
    "runs": TrainingRun,
    "episodes": Episode,
    "steps": Step,
    "interactions": Interaction,
    "preference_queries": PreferenceQuery,
    "evaluations": Evaluation,
    "attention_events": AttentionEvent,
}


def table_columns(name: str, table: list[Row]) -> list[str]:
    """The header of table ``name``: known even when the table has no row."""
    if name in TABLE_MODELS:
        return [exported_name(c) for c in columns(TABLE_MODELS[name])]
    if name == "questionnaire_answers":
        return ANSWER_COLUMNS
    if name == "evaluation_episodes":
        return EVALUATION_EPISODE_COLUMNS
    if name == "condition_actions":
        return ACTION_COLUMNS
    if name == "pre_session_checks":
        return CHECK_COLUMNS
    return list(table[0]) if table else []


def study_tables(session: Session, study: Study) -> dict[str, list[Row]]:
    """Every table of the study's data, filtered to the study, as lists of rows."""
    participants = select(Participant.id).where(Participant.study_id == study.id)
    runs = select(TrainingRun.id).where(TrainingRun.participant_id.in_(participants))
    episodes = select(Episode.id).where(Episode.run_id.in_(runs))
    responses = rows(
        session,
        QuestionnaireResponse,
        lambda q: q.where(QuestionnaireResponse.participant_id.in_(participants)),
    )
    evaluations = rows(session, Evaluation, lambda q: q.where(Evaluation.run_id.in_(runs)))
    people = rows(session, Participant, lambda q: q.where(Participant.study_id == study.id))
    return {
        "studies": rows(session, Study, lambda q: q.where(Study.id == study.id)),
        "conditions": rows(session, Condition, lambda q: q.where(Condition.study_id == study.id)),
        "condition_actions": action_rows(list(study.conditions)),
        "participants": people,
        "pre_session_checks": check_rows(people),
        "questionnaire_responses": responses,
        "questionnaire_answers": answer_rows(responses),
        "runs": rows(session, TrainingRun, lambda q: q.where(TrainingRun.id.in_(runs))),
        "episodes": rows(session, Episode, lambda q: q.where(Episode.run_id.in_(runs))),
        "steps": rows(session, Step, lambda q: q.where(Step.episode_id.in_(episodes))),
        "interactions": rows(session, Interaction, lambda q: q.where(Interaction.run_id.in_(runs))),
        "preference_queries": rows(
            session, PreferenceQuery, lambda q: q.where(PreferenceQuery.run_id.in_(runs))
        ),
        "evaluations": evaluations,
        "evaluation_episodes": evaluation_episode_rows(evaluations),
        "attention_events": rows(
            session,
            AttentionEvent,
            lambda q: q.where(AttentionEvent.participant_id.in_(participants)),
        ),
    }


def plain(value: Any) -> Any:
    """A value as JSON can hold it: datetimes in Unix seconds, as every time of the export."""
    return unix_seconds(value)


def inert(text: str) -> str:
    """Text a spreadsheet shows as text: a ``'`` before what would start a formula.

    Any string that starts with ``= + - @``, a tab or a carriage return, "-5" too: a string
    is what a participant typed, and a number answer is stored as a number, which stays one.
    """
    return "'" + text if text.startswith(FORMULA_STARTS) else text


def cell(value: Any) -> Any:
    """A CSV cell: lists and dicts as JSON, None empty, strings never a formula."""
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    if value is None:
        return ""
    value = plain(value)
    return inert(value) if isinstance(value, str) else value


def to_csv(table: list[Row], header: list[str] | None = None) -> str:
    """The rows as CSV under ``header`` (default: the first row's keys), written even when
    there is no row, so that every file reads as a table. Lines end in CRLF (RFC 4180), so a
    cell with a carriage return of its own is quoted and reads back whole."""
    fieldnames = header if header is not None else (list(table[0]) if table else [])
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=fieldnames, lineterminator="\r\n")
    writer.writeheader()
    writer.writerows({k: cell(v) for k, v in r.items()} for r in table)
    return buffer.getvalue()


def to_json(table: list[Row]) -> str:
    """The rows as a JSON array of objects."""
    return json.dumps([{k: plain(v) for k, v in r.items()} for r in table], indent=1)


def time_columns(name: str) -> list[str]:
    """The exported names of table ``name``'s points in time (none for the derived tables)."""
    model = TABLE_MODELS.get(name)
    if name == "pre_session_checks":
        return ["t_measured_unix"]
    return [] if model is None else [exported_name(c) for c in columns(model) if is_time(c)]


def export_readme(tables: dict[str, list[Row]]) -> str:
    """The export's README.md: its files and its one convention for times."""
    lines = [
        "# A Coachable study's data",
        "",
        "Every table is here twice with the same rows and columns: `<table>.csv` (RFC 4180,",
        "lists and objects as JSON, a `'` before text that would start a spreadsheet formula)",
        "and `<table>.json` (an array of objects, text as it was).",
        "",
        "## Times",
        "",
        "Every point in time, in every table, is seconds since the Unix epoch",
        "(1970-01-01 00:00:00 UTC) as a decimal number at full precision (microseconds and",
        f"finer), in a column whose name ends in `{TIME_SUFFIX}`. Subtract two of them for a",
        "latency. `t_browser_unix` and `t_shown_browser_unix` are on the participant's browser",
        "clock, every other time on the server's; `clock_offset` (browser minus server,",
        "seconds) maps one onto the other. Columns without the suffix are no points in time:",
        "durations (`_s` seconds, `_ms` milliseconds), `rtt_min` and `clock_offset` (seconds).",
        "",
        "| table | its times |",
        "| --- | --- |",
    ]
    for name in tables:
        times = time_columns(name)
        lines.append(f"| `{name}` | {', '.join(f'`{t}`' for t in times) or '–'} |")
    return "\n".join(lines) + "\n"


def export_files(tables: dict[str, list[Row]]) -> dict[str, str]:
    """File name → text: ``<table>.csv`` and ``<table>.json`` for every table, and the
    README.md that says how times are written."""
    files = {"README.md": export_readme(tables)}
    for name, table in tables.items():
        files[f"{name}.csv"] = to_csv(table, table_columns(name, table))
        files[f"{name}.json"] = to_json(table)
    return files


def export_zip(slug: str, tables: dict[str, list[Row]]) -> bytes:
    """Every file in one zip, under a folder named after the study."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, content in export_files(tables).items():
            archive.writestr(f"{slug}/{name}", content)
    return buffer.getvalue()


def write_export(out: Path, tables: dict[str, list[Row]]) -> list[Path]:
    """Write every file into ``out`` (created if needed); returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, content in export_files(tables).items():
        path = out / name
        path.write_text(content, encoding="utf-8")
        written.append(path)
    return written


def tables_for_slug(session: Session, slug: str) -> dict[str, list[Row]] | None:
    """``study_tables`` of the study with link ``slug``; None if there is none."""
    study = session.scalar(select(Study).where(Study.slug == slug))
    return None if study is None else study_tables(session, study)
