"""Attention checks: a question whose label instructs the answer, shown as a choice; a wrong
answer is recorded, and screens the participant out where the question and the study say so."""

from __future__ import annotations

import html
import re
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError
from sqlalchemy import select

from server.db.models import Participant, QuestionnaireResponse, Study
from server.forms.schema import Form, failed_checks, localize, screening_checks, validate_answers
from server.i18n import t
from tests.participants.conftest import add_study

CHECK = {
    "id": "attention",
    "kind": "attention",
    "label": {"en": "To show that you read this, choose “Blue”.", "de": "Wählen Sie „Blau“."},
    "options": [
        {"value": "red", "label": {"en": "Red", "de": "Rot"}},
        {"value": "blue", "label": {"en": "Blue", "de": "Blau"}},
        {"value": "green", "label": {"en": "Green", "de": "Grün"}},
    ],
    "instructed": "blue",
}


def form_with(check: dict[str, Any]) -> dict[str, Any]:
    """A demographics form of one age question and the attention check."""
    return {
        "id": "about_you",
        "languages": ["en", "de"],
        "title": {"en": "About you", "de": "Über Sie"},
        "questions": [
            {"id": "age", "kind": "number", "label": {"en": "Age", "de": "Alter"}, "min": 18},
            check,
        ],
    }


def test_a_check_is_shown_as_a_choice_and_failed_by_any_other_option() -> None:
    form = Form.model_validate(form_with({**CHECK, "screen_out": True}))
    shown = localize(form, "en")["questions"][1]
    assert shown["kind"] == "choice" and "instructed" not in shown
    assert [o["value"] for o in shown["options"]] == ["red", "blue", "green"]
    clean, errors = validate_answers(form, {"age": "30", "attention": "red"}, "en")
    assert errors == {} and clean == {"age": 30.0, "attention": "red"}
    assert failed_checks(form, clean) == ["attention"] == screening_checks(form, clean)
    assert failed_checks(form, {**clean, "attention": "blue"}) == []
    _, errors = validate_answers(form, {"age": "30", "attention": "purple"}, "en")
    assert errors == {"attention": t("en", "form.errors.invalid_option")}
    recorded = Form.model_validate(form_with(CHECK))
    assert (
        failed_checks(recorded, clean) == ["attention"] and screening_checks(recorded, clean) == []
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"instructed": None}, "instructed: an attention check needs the option to choose"),
        ({"instructed": "black"}, "instructed: 'black' is not one of the options"),
        ({"kind": "choice"}, "instructed does not apply to a choice question"),
    ],
)
def test_a_check_names_what_is_wrong(change: dict[str, Any], message: str) -> None:
    with pytest.raises(ValidationError, match=re.escape(message)):
        Form.model_validate(form_with({**CHECK, **change}))


def consented(client: TestClient, slug: str) -> dict[str, str]:
    """A new participant past the consent (API); their headers."""
    token = client.post(f"/api/studies/{slug}/participants", json={}).json()["token"]
    headers = {"Authorization": f"Bearer {token}"}
    r = client.post(
        "/api/participant/pages/0", json={"answers": {"consent": True}}, headers=headers
    )
    assert r.status_code == 200, r.text
    return headers


def rows(app: Any, slug: str) -> list[tuple[str | None, int, dict[str, Any]]]:
    """(screened_out, progress, demographics answers) per participant of ``slug``."""

    def load(session: Any) -> list[tuple[str | None, int, dict[str, Any]]]:
        study = session.scalar(select(Study).where(Study.slug == slug))
        found = []
        for p in session.scalars(select(Participant).where(Participant.study_id == study.id)):
            answers = session.scalar(
                select(QuestionnaireResponse.answers).where(
                    QuestionnaireResponse.participant_id == p.id,
                    QuestionnaireResponse.name == "demographics",
                )
            )
            found.append((p.screened_out, p.progress, answers))
        return found

    return app.state.db.call(load)


def test_a_failed_screening_check_screens_out_a_passed_one_goes_on(app) -> None:
    add_study(
        app,
        "attentive",
        questionnaires={"demographics": form_with({**CHECK, "screen_out": True})},
        screen_out_url="https://app.prolific.example/complete?cc=ATTN&p={PROLIFIC_PID}",
    )
    client = TestClient(app)
    failing, passing = consented(client, "attentive"), consented(client, "attentive")
    answers = {"age": 30, "attention": "green"}
    failed = client.post("/api/participant/pages/1", json={"answers": answers}, headers=failing)
    assert failed.status_code == 200 and failed.json()["screened_out"] == "attention_check"
    passed = client.post(
        "/api/participant/pages/1",
        json={"answers": {**answers, "attention": "blue"}},
        headers=passing,
    )
    assert passed.json()["screened_out"] is None and passed.json()["page"]["kind"] == "instructions"
    assert sorted(rows(app, "attentive"), key=str) == sorted(
        [
            ("attention_check", 1, {"age": 30, "attention": "green"}),
            (None, 2, {"age": 30, "attention": "blue"}),
        ],
        key=str,
    )


def test_the_html_form_screens_out_and_shows_the_screen_out_page(app, browsers) -> None:
    add_study(
        app,
        "attentive-html",
        questionnaires={"demographics": form_with({**CHECK, "screen_out": True})},
        screen_out_code="ATTN",
    )
    browser = browsers()
    browser.post("/s/attentive-html/join", data={"language": "en"})
    code_page = browser.post("/s/attentive-html/pages/0", data={"consent": "yes"})
    form = browser.post("/s/attentive-html/pages/0/code")
    assert code_page.status_code == form.status_code == 200
    assert 'name="attention"' in form.text and 'value="blue"' in form.text
    page = browser.post("/s/attentive-html/pages/1", data={"age": "40", "attention": "red"})
    assert 'data-reason="attention_check"' in page.text
    assert 'data-testid="screen-out-code">ATTN<' in page.text
    assert html.unescape(page.text).count(t("en", "screen_out.title")) >= 1
    # Screened out, the participant has left the study's steps: the header counts none.
    assert 'data-testid="progress"' not in page.text


def test_without_screen_out_a_failed_check_is_only_recorded(app) -> None:
    add_study(
        app,
        "recorded",
        questionnaires={"demographics": form_with({**CHECK, "screen_out": True})},
    )
    client = TestClient(app)
    headers = consented(client, "recorded")
    r = client.post(
        "/api/participant/pages/1",
        json={"answers": {"age": 22, "attention": "red"}},
        headers=headers,
    )
    assert r.json()["screened_out"] is None and r.json()["page"]["kind"] == "instructions"
    assert rows(app, "recorded") == [(None, 2, {"age": 22, "attention": "red"})]
