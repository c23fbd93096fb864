"""Exports contain every row of the study, and only the study's."""

from __future__ import annotations

import csv
import io
import json
import zipfile

from sqlalchemy import text

from coachable.cli import main
from tests.admin.conftest import make_app
from tests.admin.seed import EPISODES, PARTICIPANTS, RUNS, seed_study

TABLES = {
    "participants": "SELECT count(*) FROM participant",
    "questionnaire_responses": "SELECT count(*) FROM questionnaire_response",
    "runs": "SELECT count(*) FROM training_run",
    "episodes": "SELECT count(*) FROM episode",
    "steps": "SELECT count(*) FROM step",
    "interactions": "SELECT count(*) FROM interaction",
    "evaluations": "SELECT count(*) FROM evaluation",
}


def counts_in_db(db):
    return {name: db.call(lambda s, q=q: s.execute(text(q)).scalar()) for name, q in TABLES.items()}


def test_zip_from_the_dashboard_holds_every_row(app, admin_client):
    seed_study(app.state.db)
    expected = counts_in_db(app.state.db)
    # 5 participants × 2 conditions × 3 tries = 30 runs; one of them stopped after 2 of 4 episodes.
    assert expected["runs"] == 2 * PARTICIPANTS * RUNS
    assert expected["episodes"] == 2 * PARTICIPANTS * RUNS * EPISODES - 2
    assert expected["steps"] == 3 * expected["episodes"]
    response = admin_client.get("/admin/studies/results/export.zip")
    assert response.status_code == 200 and response.headers["content-type"] == "application/zip"
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    for name, count in expected.items():
        with archive.open(f"results/{name}.csv") as f:
            table = list(csv.DictReader(io.TextIOWrapper(f, "utf-8")))
        assert len(table) == count, name
        assert len(json.loads(archive.read(f"results/{name}.json"))) == count, name
    answers = json.loads(archive.read("results/questionnaire_answers.json"))
    assert len(answers) == 2 * PARTICIPANTS
    participants = json.loads(archive.read("results/participants.json"))
    assert all("token" not in p for p in participants), "tokens are secrets"
    steps = list(csv.DictReader(io.StringIO(archive.read("results/steps.csv").decode())))
    assert json.loads(steps[1]["observation"]) == [-0.4, 0.0]


def test_export_command_writes_only_the_study(tmp_path, capsys):
    app = make_app(tmp_path / "export.db")
    seed_study(app.state.db, "first", seed=1)
    seed_study(app.state.db, "second", seed=2)
    app.state.db.close()
    out = tmp_path / "out"
    assert main(["export", "second", "--out", str(out), "--db", str(tmp_path / "export.db")]) == 0
    assert "30 runs" in capsys.readouterr().out
    runs = json.loads((out / "runs.json").read_text())
    assert len(runs) == 2 * PARTICIPANTS * RUNS
    episodes = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(episodes) == 2 * PARTICIPANTS * RUNS * EPISODES - 2
    assert {int(e["run_id"]) for e in episodes} == {r["id"] for r in runs}
    assert main(["export", "missing", "--out", str(out), "--db", str(tmp_path / "export.db")]) == 2
