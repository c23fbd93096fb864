"""``coachable pilot``: simulated participants through a study's real flow, marked as pilots.

A two-condition study is piloted by three simulated participants with the command's own
server on loopback; every table holds their rows, each participant is marked pilot; the
results with the pilots shown have both conditions' curves and the Wilcoxon tests on three
pairs, without them nothing; a real participant's rows survive ``--delete``, which removes
exactly the pilots'.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text

from coachable.cli import main
from server.admin.accounts import create_admin
from server.analysis.results import results_for_slug
from server.app import create_app
from server.db.engine import Database
from server.export.tables import tables_for_slug
from server.forms.schema import load_template
from server.participants.service import create_participant, give_consent
from server.pilot.answers import plausible_answers
from server.settings import Settings
from server.studies.service import create_study, get_study
from server.studies.spec import StudySpec
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf, log_in
from tests.database import database_arg, database_settings
from tests.server.conftest import fast_condition

SLUG = "pilot-two"
TABLES = (
    "participant",
    "questionnaire_response",
    "training_run",
    "episode",
    "step",
    "interaction",
    "checkpoint",
    "evaluation",
)


def two_conditions() -> StudySpec:
    """Advice and TAMER feedback on Mountain Car, fast, the first with a familiarization."""
    return StudySpec(
        slug=SLUG,
        name="Pilot of two",
        condition_order="latin",
        evaluation={"episodes": 2},
        conditions=[
            fast_condition(name="Advice", step_wait_ms=10, familiarization=True),
            fast_condition(
                name="TAMER",
                algorithm="tamer",
                interaction="feedback",
                hyperparameters={},
                step_wait_ms=10,
            ),
        ],
    )


def counts(db: Database, pilot: bool) -> dict[str, int]:
    """Rows per table that belong to pilot (or to real) participants."""
    where = {
        "participant": "p.id = t.id",
        "questionnaire_response": "p.id = t.participant_id",
        "training_run": "p.id = t.participant_id",
        "episode": "p.id = (SELECT participant_id FROM training_run r WHERE r.id = t.run_id)",
        "step": "p.id = (SELECT r.participant_id FROM training_run r JOIN episode e "
        "ON e.run_id = r.id WHERE e.id = t.episode_id)",
        "interaction": "p.id = (SELECT participant_id FROM training_run r WHERE r.id = t.run_id)",
        "checkpoint": "p.id = (SELECT participant_id FROM training_run r WHERE r.id = t.run_id)",
        "evaluation": "p.id = (SELECT participant_id FROM training_run r WHERE r.id = t.run_id)",
    }
    flag = "p.pilot" if pilot else "NOT p.pilot"
    return {
        table: db.call(
            lambda s, table=table: s.execute(
                text(
                    f"SELECT count(*) FROM {table} t WHERE EXISTS "
                    f"(SELECT 1 FROM participant p WHERE {where[table]} AND {flag})"
                )
            ).scalar_one()
        )
        for table in TABLES
    }


def real_participant(session: Any) -> str:
    """A real participant who joined and consented: rows the pilot's deletion must keep."""
    participant, _ = create_participant(session, get_study(session, SLUG))
    give_consent(session, participant, 0)
    return participant.code


def results_page(path: Path, query: str) -> str:
    """The dashboard's results page, logged in."""
    settings = Settings(**database_settings(path), seed_demo=False, workers=1)
    app = create_app(settings)
    try:
        client = TestClient(app)
        assert log_in(client).status_code == 303
        response = client.get(f"/admin/studies/{SLUG}/results{query}")
        assert response.status_code == 200
        return response.text
    finally:
        app.state.db.close()


def test_a_pilot_of_three_takes_both_conditions_and_is_deleted_alone(tmp_path: Path) -> None:
    path = tmp_path / "coachable.db"
    db_arg = database_arg(path)
    assert main(["db", "upgrade", "--db", db_arg]) == 0
    db = Database(Settings(**database_settings(path)).url)
    try:
        db.call(create_study, two_conditions())
        real = db.call(real_participant)
        db.call(create_admin, USERNAME, PASSWORD)

        assert main(["pilot", SLUG, "--participants", "3", "--db", db_arg]) == 0

        pilots = counts(db, pilot=True)
        assert pilots["participant"] == 3
        # Consent, demographics, an impression per condition, the final questions: 5 each.
        assert pilots["questionnaire_response"] == 3 * 5
        # A familiarization and a training run of Advice, a training run of TAMER.
        assert pilots["training_run"] == 3 * 3
        assert pilots["evaluation"] == 3 * 2  # the training runs' learned models
        for table in ("episode", "step", "interaction", "checkpoint"):
            assert pilots[table] > 0, table
        assert counts(db, pilot=False) == {
            **dict.fromkeys(TABLES, 0),
            "participant": 1,
            "questionnaire_response": 1,
        }
        finished = db.call(
            lambda s: s.execute(
                text("SELECT count(*) FROM participant WHERE pilot AND finished_at IS NOT NULL")
            ).scalar_one()
        )
        assert finished == 3

        # The results with the pilots are what the real study's analysis will show.
        shown = db.call(results_for_slug, SLUG, 0.95, 0.05, True)
        assert shown["participants"] == 3 and shown["pilots"] == {"shown": True, "count": 3}
        for condition in shown["conditions"]:
            assert condition["runs_in_curve"] == 3, condition["name"]
            assert len(condition["curve"]["mean"]) == 2
        between = {t["metric"]: t for t in shown["between_conditions"]}
        assert between["training_return"]["n"] == 3
        assert between["evaluation_return"]["n"] == 3
        hidden = db.call(results_for_slug, SLUG, 0.95, 0.05, False)
        assert hidden["participants"] == 0 and hidden["pilots"] == {"shown": False, "count": 3}
        assert [c["runs"] for c in hidden["conditions"]] == [0, 0]
        assert all(t["n"] == 0 for t in hidden["between_conditions"])

        with_pilots = results_page(path, "?pilots=true")
        assert 'data-shown="true" data-count="3"' in with_pilots
        assert with_pilots.count('data-metric="training_return"') == 1
        without = results_page(path, "")
        assert 'data-shown="false" data-count="3"' in without

        exported = db.call(tables_for_slug, SLUG)
        assert sorted(p["pilot"] for p in exported["participants"]) == [False, True, True, True]

        assert main(["pilot", SLUG, "--delete", "--db", db_arg]) == 0
        assert counts(db, pilot=True) == dict.fromkeys(TABLES, 0)
        assert counts(db, pilot=False)["participant"] == 1
        assert counts(db, pilot=False)["questionnaire_response"] == 1
        codes = db.call(lambda s: s.execute(text("SELECT code FROM participant")).scalars().all())
        assert codes == [real]
    finally:
        db.close()


@pytest.mark.parametrize("template", ["demographics", "final_taxi", "impression"])
def test_plausible_answers_pass_the_forms_own_check(template: str) -> None:
    from server.forms.schema import validate_answers

    form = load_template(template)
    for seed in range(20):
        answers = plausible_answers(form, random.Random(seed))
        clean, errors = validate_answers(form, answers, "en")
        assert errors == {}, (seed, answers)
        assert set(clean) == {q.id for q in form.questions}


def test_the_dashboard_pilots_in_the_background_and_deletes_in_one_action(tmp_path: Path) -> None:
    import time

    import httpx

    from tests.server.conftest import start_server

    server = start_server(tmp_path / "coachable.db")
    try:
        server.db.call(create_study, two_conditions())
        server.db.call(create_admin, USERNAME, PASSWORD)
        with httpx.Client(base_url=server.url, timeout=30, follow_redirects=True) as client:
            login = form_csrf(client.get("/admin/login").text)
            client.post(
                "/admin/login",
                data={"username": USERNAME, "password": PASSWORD, "csrf_token": login},
            )
            study_page = client.get(f"/admin/studies/{SLUG}").text
            assert f'href="/admin/studies/{SLUG}/pilots"' in study_page
            csrf = form_csrf(client.get(f"/admin/studies/{SLUG}/pilots").text)
            started = client.post(
                f"/admin/studies/{SLUG}/pilots",
                data={"participants": "2", "teacher": "human-like", "csrf_token": csrf},
            )
            assert started.status_code == 200  # the pilot page, after the redirect
            assert "Pilot running" in started.text or "Last pilot" in started.text
            deadline = time.monotonic() + 120
            while not (state := client.get(f"/api/admin/studies/{SLUG}/pilots").json())["progress"][
                "done"
            ]:
                assert time.monotonic() < deadline, state
                time.sleep(0.5)
            assert state["progress"]["finished"] == 2, state
            assert (state["pilots"], state["participants"]) == (2, 0)
            page = client.get(f"/admin/studies/{SLUG}/pilots").text
            assert 'data-done="true" data-finished="2" data-failed="0"' in page
            deleted = client.post(f"/admin/studies/{SLUG}/pilots/delete", data={"csrf_token": csrf})
            assert deleted.status_code == 200
            assert 'data-pilots="0"' in deleted.text
        assert counts(server.db, pilot=True) == dict.fromkeys(TABLES, 0)
    finally:
        server.stop()


def test_a_pilot_passes_attention_checks() -> None:
    from server.forms.schema import Form, failed_checks
    from tests.participants.test_attention_checks import CHECK, form_with

    form = Form.model_validate(form_with({**CHECK, "screen_out": True}))
    for seed in range(10):
        answers = plausible_answers(form, random.Random(seed))
        assert failed_checks(form, answers) == []
