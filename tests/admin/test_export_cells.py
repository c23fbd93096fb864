"""Exported CSV cells are never formulas, and every CSV file has its header, rows or not."""

from __future__ import annotations

import csv
import json

from server.db.models import QuestionnaireResponse
from server.export.tables import tables_for_slug, write_export
from server.participants.service import create_participant
from server.studies.service import get_study
from tests.admin.conftest import make_app
from tests.server.conftest import add_study, fast_condition

PID = '=HYPERLINK("http://evil.example/?x="&A1,"click")'
TYPED = {
    "equals": "=1+1",
    "plus": "+1",
    "minus_text": "-5",
    "at": "@SUM(A1:A2)",
    "tab": "\tcmd",
    "return": "\rcmd",
    "plain": "fine, = inside",
}
NUMBERS = {"negative": -1.5, "count": -3}


def seeded(session, slug: str) -> None:
    participant, _ = create_participant(session, get_study(session, slug), "en", PID)
    session.add(
        QuestionnaireResponse(
            participant_id=participant.id,
            page=1,
            name="demographics",
            answers={**TYPED, **NUMBERS, "several": ["=x", "y"]},
        )
    )


def read_csv(path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(encoding="utf-8", newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def test_csv_cells_that_would_start_a_formula_are_text_and_json_is_verbatim(tmp_path):
    app = make_app(tmp_path / "cells.db")
    add_study(app.state.db, "cells", fast_condition())
    app.state.db.call(seeded, "cells")
    out = tmp_path / "out"
    write_export(out, app.state.db.call(tables_for_slug, "cells"))
    app.state.db.close()

    _, participants = read_csv(out / "participants.csv")
    assert participants[0]["external_id"] == "'" + PID
    _, answers = read_csv(out / "questionnaire_answers.csv")
    cells = {a["question"]: a["answer"] for a in answers}
    for question, typed in TYPED.items():
        expected = typed if question == "plain" else "'" + typed
        assert cells[question] == expected, question
    assert cells["negative"] == "-1.5" and cells["count"] == "-3", "numbers stay numbers"
    assert json.loads(cells["several"]) == ["=x", "y"], "a list is JSON, which starts with ["

    exported = json.loads((out / "participants.json").read_text(encoding="utf-8"))
    assert exported[0]["external_id"] == PID, "JSON keeps the text as it was"
    answers_json = json.loads((out / "questionnaire_answers.json").read_text(encoding="utf-8"))
    assert {a["question"]: a["answer"] for a in answers_json}["equals"] == "=1+1"


def test_every_csv_file_has_a_header_even_without_rows(tmp_path):
    app = make_app(tmp_path / "empty.db")
    add_study(app.state.db, "empty", fast_condition())
    app.state.db.call(
        lambda s: create_participant(s, get_study(s, "empty"), "en", None)
    )  # a participant, no run, no answer
    out = tmp_path / "out"
    written = write_export(out, app.state.db.call(tables_for_slug, "empty"))
    app.state.db.close()
    empty = []
    for path in (p for p in written if p.suffix == ".csv"):
        header, rows = read_csv(path)
        assert header, f"{path.name} has no header"
        if not rows:
            empty.append(path.name)
    assert {"steps.csv", "runs.csv", "questionnaire_answers.csv", "evaluation_episodes.csv"} <= set(
        empty
    )
    header, _ = read_csv(out / "questionnaire_answers.csv")
    assert header == [
        "response_id",
        "participant_id",
        "questionnaire",
        "page",
        "condition_id",
        "question",
        "answer",
    ]
    header, _ = read_csv(out / "steps.csv")
    assert "episode_id" in header and "token" not in header
