"""A participant withdraws: the researcher types their code and every row of their data goes."""

from __future__ import annotations

import asyncio
import logging
import re

import httpx
from sqlalchemy import func, select

from coachable.cli import main
from server.admin.accounts import create_admin
from server.admin.withdrawal import held_data, participant_by_code
from server.db.engine import Database
from server.db.models import (
    AttentionEvent,
    Checkpoint,
    Episode,
    Evaluation,
    Interaction,
    Participant,
    PreferenceQuery,
    QuestionnaireResponse,
    Step,
    TrainingRun,
)
from server.live.sim_client import SimulatedPage
from server.participants.service import token_hash
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf, make_app
from tests.admin.seed import seed_study
from tests.database import database_arg
from tests.server.conftest import add_study, fast_condition, join_training, start_server

TABLES = {
    Step: "steps",
    Interaction: "interactions",
    PreferenceQuery: "preference queries",
    AttentionEvent: "attention events",
    Checkpoint: "checkpoints",
    Evaluation: "evaluations",
    Episode: "episodes",
    TrainingRun: "runs",
    QuestionnaireResponse: "questionnaire answers",
    Participant: None,
}
"""The tables that hold participants' data, with the names ``held_data`` counts them by."""


def totals(db) -> dict[type, int]:
    """Rows in every table that holds participants' data."""

    def count(session):
        return {m: session.scalar(select(func.count()).select_from(m)) for m in TABLES}

    return db.call(count)


def with_checkpoint_and_evaluation(session, code: str) -> int:
    """The participant's id, after giving their first run a checkpoint and an evaluation."""
    participant = session.scalar(select(Participant).where(Participant.code == code))
    run = session.scalar(select(TrainingRun).where(TrainingRun.participant_id == participant.id))
    session.add(
        Checkpoint(run_id=run.id, kind="run", episodes_done=4, episode_index=4, agent=b"model")
    )
    session.add(Evaluation(run_id=run.id, model="q", episodes=2, status="pending"))
    episode = session.scalar(select(Episode).where(Episode.run_id == run.id))
    session.add(
        AttentionEvent(
            participant_id=participant.id,
            episode_id=episode.id,
            kind="hidden",
            t_browser=1.0,
            t_server=1.0,
            t_received=1.0,
        )
    )
    return participant.id


def test_a_withdrawal_deletes_every_row_of_the_participant_and_nothing_else(
    app, admin_client, caplog
):
    caplog.set_level(logging.INFO)
    db = app.state.db
    seed_study(db)
    pid = db.call(with_checkpoint_and_evaluation, "RESU0001")
    held = db.call(held_data, pid)
    assert held == {
        "steps": 2 * 3 * 4 * 3,
        "interactions": held["interactions"],
        "preference queries": 0,
        "attention events": 1,
        "checkpoints": 1,
        "evaluations": 1,
        "episodes": 2 * 3 * 4,
        "runs": 6,
        "questionnaire answers": 2,
    }
    assert held["interactions"] > 0
    before = totals(db)
    assert admin_client.get("/api/admin/studies/results/results").json()["participants"] == 5

    shown = admin_client.get(f"/admin/participants/{pid}")
    assert shown.status_code == 200
    assert "delete all their data: 72 steps" in shown.text
    assert "Type the code RESU0001 to confirm" in shown.text

    # A wrong code deletes nothing and does not say which code it takes.
    wrong = admin_client.post(
        f"/admin/participants/{pid}/withdraw",
        data={"code": "RESU0002", "csrf_token": admin_client.csrf},
    )
    assert wrong.status_code == 400
    error = re.search(r'data-testid="withdraw-error">([^<]*)<', wrong.text).group(1)
    assert "&#39;RESU0002&#39; is not this participant&#39;s code" in error
    assert "RESU0001" not in error
    assert totals(db) == before

    # The right code (as typed, in lower case) deletes the participant's rows, and only those.
    done = admin_client.post(
        f"/admin/participants/{pid}/withdraw",
        data={"code": " resu0001 ", "csrf_token": admin_client.csrf},
        follow_redirects=False,
    )
    assert done.status_code == 303
    # No code in the URL, which the access log keeps.
    assert done.headers["location"] == "/admin/participants?study=results&withdrawn=1"
    listed = admin_client.get(done.headers["location"])
    assert "The participant was withdrawn" in listed.text
    assert ">RESU0001<" not in listed.text and ">RESU0002<" in listed.text
    after = totals(db)
    for model, name in TABLES.items():
        gone = 1 if name is None else held[name]
        assert after[model] == before[model] - gone, model.__name__
    assert db.call(held_data, pid) == dict.fromkeys(held, 0)
    assert admin_client.get(f"/admin/participants/{pid}").status_code == 404
    # The participant's token opens nothing any more; the study's results go on without them.
    me = admin_client.get("/api/participant", headers={"Authorization": "Bearer results-token-1"})
    assert me.status_code == 401
    results = admin_client.get("/api/admin/studies/results/results")
    assert results.status_code == 200 and results.json()["participants"] == 4
    logged = [r.getMessage() for r in caplog.records]
    assert any(f"participant #{pid} of study results withdrawn by researcher" in m for m in logged)
    assert not any("RESU0001" in m for m in logged), "the code is in no log line"
    assert any("72 steps" in m for m in logged)


def test_the_api_withdraws_with_the_csrf_token_and_the_code(app, admin_client):
    db = app.state.db
    seed_study(db)
    pid = db.call(lambda s: s.scalar(select(Participant.id).where(Participant.code == "RESU0003")))
    held = db.call(held_data, pid)
    url = f"/api/admin/participants/{pid}"

    def delete(code: str, **kwargs):
        return admin_client.request("DELETE", url, json={"code": code}, **kwargs)

    assert delete("RESU0003").status_code == 403  # no CSRF
    csrf = {"X-CSRF-Token": admin_client.csrf}
    in_url = admin_client.delete(url, params={"code": "RESU0003"}, headers=csrf)
    assert in_url.status_code == 400 and "request body" in in_url.json()["detail"]
    wrong = delete("RESU0004", headers=csrf)
    assert wrong.status_code == 400 and "RESU0003" not in wrong.json()["detail"]
    assert "'RESU0004' is not this participant's code" in wrong.json()["detail"]
    done = delete("RESU0003", headers=csrf)
    assert done.status_code == 200
    assert done.json() == {"code": "RESU0003", "study": "results", "deleted": held}
    again = delete("RESU0003", headers=csrf)
    assert again.status_code == 404


def test_a_participant_training_now_is_not_withdrawn_until_their_session_ends(tmp_path):
    server = start_server(tmp_path / "coachable.db", grace_period=1.0)
    try:
        server.db.call(create_admin, USERNAME, PASSWORD)
        add_study(server.db, "busy", fast_condition(episodes_per_run=1))
        token = join_training(server.url, "busy")
        pid = server.db.call(
            lambda s: s.scalar(
                select(Participant.id).where(Participant.token_hash == token_hash(token))
            )
        )
        code = server.db.call(lambda s: s.get(Participant, pid).code)

        async def scenario():
            async with httpx.AsyncClient(base_url=server.url, timeout=30) as client:
                login = form_csrf((await client.get("/admin/login")).text)
                await client.post(
                    "/admin/login",
                    data={"username": USERNAME, "password": PASSWORD, "csrf_token": login},
                )
                csrf = {"X-CSRF-Token": form_csrf((await client.get("/admin")).text)}
                page = SimulatedPage(server.ws_url, token)
                await page.open()
                await page.wait_paint(lambda p: p.step >= 3)
                refused = await client.request(
                    "DELETE", f"/api/admin/participants/{pid}", json={"code": code}, headers=csrf
                )
                await page.close()
                # The page has gone; once the grace period is over the session ends.
                deadline = asyncio.get_running_loop().time() + 60
                while pid in server.app.state.hub.sessions:
                    assert asyncio.get_running_loop().time() < deadline
                    await asyncio.sleep(0.2)
                done = await client.request(
                    "DELETE", f"/api/admin/participants/{pid}", json={"code": code}, headers=csrf
                )
                return refused, done

        refused, done = asyncio.run(scenario())
        assert refused.status_code == 409 and "training right now" in refused.json()["detail"]
        assert done.status_code == 200 and done.json()["deleted"]["steps"] > 0
        assert server.db.call(held_data, pid) == dict.fromkeys(done.json()["deleted"], 0)
    finally:
        server.stop()


def test_the_withdraw_command_deletes_by_study_and_code(tmp_path, capsys):
    path = tmp_path / "withdraw.db"
    app = make_app(path)
    db = app.state.db
    seed_study(db)
    pid = db.call(participant_by_code, "results", "RESU0002")
    held = db.call(held_data, pid)
    before = totals(db)
    db.close()
    where = ["--db", database_arg(path)]

    assert main(["withdraw", "results", "resu0002", "--dry-run", *where]) == 0
    assert capsys.readouterr().out.startswith("would delete participant RESU0002 and 72 steps, ")
    assert main(["withdraw", "results", "RESU0009", *where]) == 2
    assert "no participant 'RESU0009' in study 'results'" in capsys.readouterr().err
    assert main(["withdraw", "other", "RESU0002", *where]) == 2
    db = Database(app.state.settings.url)
    try:
        assert totals(db) == before
        assert main(["withdraw", "results", "RESU0002", *where]) == 0
        out = capsys.readouterr().out
        assert out.startswith("deleted participant RESU0002 of results and 72 steps, ")
        assert f"{held['interactions']} interactions" in out
        assert db.call(held_data, pid) == dict.fromkeys(held, 0)
        assert totals(db)[Participant] == before[Participant] - 1
    finally:
        db.close()
