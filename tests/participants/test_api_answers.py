"""The JSON API checks a page's answers exactly as the page's HTML form does."""

from __future__ import annotations

from typing import Any

import pytest
from sqlalchemy import select

from server.db.models import QuestionnaireResponse
from server.i18n import t
from server.participants.pages import ANSWERS_TOTAL
from server.participants.service import participant_by_token
from tests.participants.conftest import add_study

OWN_FORM = {
    "id": "about_you",
    "languages": ["en"],
    "title": {"en": "About you"},
    "questions": [
        {
            "id": "hand",
            "kind": "choice",
            "label": {"en": "Hand"},
            "options": [
                {"value": "left", "label": {"en": "left"}},
                {"value": "right", "label": {"en": "right"}},
            ],
        },
        {
            "id": "fun",
            "kind": "likert",
            "label": {"en": "Fun"},
            "points": 5,
            "low": {"en": "none"},
            "high": {"en": "much"},
        },
        {"id": "story", "kind": "text", "label": {"en": "Story"}, "max_length": 100_000},
        {"id": "note", "kind": "text", "label": {"en": "Note"}, "required": False},
    ],
}
VALID = {"hand": "left", "fun": 4, "story": "It went well."}


@pytest.fixture(scope="module")
def study(app) -> str:
    add_study(app, "checked", languages=["en"], questionnaires={"demographics": OWN_FORM})
    return "checked"


def on_the_form(browser: Any, slug: str) -> dict[str, str]:
    """A participant who joined over the API and consented: now on the own form (page 1)."""
    token = browser.post(f"/api/studies/{slug}/participants", json={"language": "en"}).json()[
        "token"
    ]
    headers = {"Authorization": f"Bearer {token}"}
    consented = browser.post(
        "/api/participant/pages/0", json={"answers": {"consent": True}}, headers=headers
    )
    assert consented.json()["page"]["kind"] == "demographics"
    return headers


def stored(app: Any, headers: dict[str, str]) -> tuple[int, list[dict[str, Any]]]:
    """The participant's progress and every questionnaire answer stored for them."""
    token = headers["Authorization"].removeprefix("Bearer ")

    def load(session: Any) -> tuple[int, list[dict[str, Any]]]:
        participant = participant_by_token(session, token)
        responses = session.scalars(
            select(QuestionnaireResponse).where(
                QuestionnaireResponse.participant_id == participant.id
            )
        )
        return participant.progress, [r.answers for r in responses]

    return app.state.db.call(load)


REFUSED = [
    ({**VALID, "shoe_size": "44"}, "shoe_size", "form.errors.unknown_question", {}),
    ({**VALID, "hand": "both"}, "hand", "form.errors.invalid_option", {}),
    ({**VALID, "fun": 99}, "fun", "form.errors.invalid_option", {}),
    ({"hand": "left", "fun": 4}, "story", "form.errors.required", {}),
    (
        {**VALID, "note": "x" * 2001},
        "note",
        "form.errors.too_long",
        {"max": 2000, "length": 2001},
    ),
]


@pytest.mark.parametrize(("answers", "field", "key", "kwargs"), REFUSED)
def test_an_answer_the_form_does_not_take_is_refused_with_422_naming_the_field(
    app, browsers, study, answers, field, key, kwargs
):
    headers = on_the_form(browsers(), study)
    before = stored(app, headers)
    refused = browsers().post(
        "/api/participant/pages/1", json={"answers": answers}, headers=headers
    )
    assert refused.status_code == 422, refused.text
    detail = refused.json()["detail"]
    assert detail["code"] == "invalid_answers"
    assert detail["errors"] == {field: t("en", key, **kwargs)}
    assert f"answers.{field}: " in detail["message"]
    assert stored(app, headers) == before, "nothing stored, the participant stays on the page"


def test_the_api_and_the_html_form_refuse_the_same_answers_with_the_same_messages(
    app, browsers, study
):
    headers = on_the_form(browsers(), study)
    api = browsers().post(
        "/api/participant/pages/1",
        json={"answers": {"hand": "both", "fun": 99}},
        headers=headers,
    )
    browser = browsers()
    browser.post(f"/s/{study}/join", data={"language": "en"})
    browser.post(f"/s/{study}/pages/0", data={"consent": "yes"})
    browser.post(f"/s/{study}/pages/0/code")
    html = browser.post(f"/s/{study}/pages/1", data={"hand": "both", "fun": "99"})
    # The form's refusal comes back as a redirect to its page (Back never resubmits).
    assert api.status_code == 422 and [r.status_code for r in html.history] == [303]
    for message in api.json()["detail"]["errors"].values():
        assert message in html.text
    assert set(api.json()["detail"]["errors"]) == {"hand", "fun", "story"}


def test_answers_longer_together_than_the_limit_are_refused(app, browsers, study):
    headers = on_the_form(browsers(), study)
    many = {f"q{i}": "x" * 100_000 for i in range(3)}  # 300 000 characters, within the body limit
    refused = browsers().post("/api/participant/pages/1", json={"answers": many}, headers=headers)
    assert refused.status_code == 422
    length = sum(len(k) + len(v) for k, v in many.items())
    assert refused.json()["detail"]["errors"] == {
        "answers": t("en", "form.errors.too_much", max=ANSWERS_TOTAL, length=length)
    }
    assert stored(app, headers)[0] == 1


def test_valid_answers_are_stored_clean_and_the_participant_moves_on(app, browsers, study):
    headers = on_the_form(browsers(), study)
    done = browsers().post(
        "/api/participant/pages/1",
        json={"answers": {**VALID, "fun": "4", "story": "  It went well.  "}},
        headers=headers,
    )
    assert done.status_code == 200 and done.json()["page"]["kind"] == "instructions"
    progress, answers = stored(app, headers)
    assert progress == 2
    assert answers[-1] == {**VALID, "note": None}


def test_the_consent_and_the_instructions_take_nothing_else(app, browsers, study):
    browser = browsers()
    token = browser.post(f"/api/studies/{study}/participants", json={"language": "en"}).json()[
        "token"
    ]
    headers = {"Authorization": f"Bearer {token}"}
    extra = browser.post(
        "/api/participant/pages/0",
        json={"answers": {"consent": True, "smuggled": "x"}},
        headers=headers,
    )
    assert extra.status_code == 422 and set(extra.json()["detail"]["errors"]) == {"smuggled"}
    browser.post("/api/participant/pages/0", json={"answers": {"consent": True}}, headers=headers)
    browser.post("/api/participant/pages/1", json={"answers": VALID}, headers=headers)
    stray = browser.post(
        "/api/participant/pages/2", json={"answers": {"read": "yes"}}, headers=headers
    )
    assert stray.status_code == 422 and set(stray.json()["detail"]["errors"]) == {"read"}
    assert stored(app, headers)[0] == 2
