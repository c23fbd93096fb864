"""Recruiting platforms over HTTP: the link's Prolific and MTurk parameters (and the study's own)
kept with the participant and exported, filled into the completion redirect; the screen-out
code and redirect for a participant who refuses consent."""

from __future__ import annotations

import html
import re
from typing import Any

from sqlalchemy import select

from server.db.models import Participant, Study
from server.export.tables import tables_for_slug
from server.i18n import t
from tests.participants.conftest import add_study
from tests.participants.test_pages import h1, move_to_end

PROLIFIC = {"PROLIFIC_PID": "5f1a2b3c4d", "STUDY_ID": "st-9", "SESSION_ID": "se ss/1"}
MTURK = {"workerId": "A1B2C3", "assignmentId": "3XYZ", "hitId": "H-77"}


def participant_row(app: Any, slug: str) -> Participant:
    """The study's one participant."""

    def load(session: Any) -> Participant:
        study = session.scalar(select(Study).where(Study.slug == slug))
        found = session.scalar(select(Participant).where(Participant.study_id == study.id))
        session.expunge(found)
        return found

    return app.state.db.call(load)


def link_then_join(browser: Any, slug: str, query: dict[str, str]) -> Any:
    """Open the study link with ``query`` and press the language button of its page."""
    page = browser.get(f"/s/{slug}", params=query)
    action = html.unescape(
        re.search(r'<form method="post" action="([^"]*join[^"]*)"', page.text)[1]
    )
    return browser.post(action, data={"language": "en", "pid": ""})


def test_prolific_parameters_are_kept_exported_and_filled_into_the_redirect(app, browsers) -> None:
    add_study(
        app,
        "prolific",
        url_parameters=["cohort"],
        completion_code="DONE1",
        redirect_url="https://app.prolific.example/submissions/complete?cc=DONE1"
        "&pid={PROLIFIC_PID}&s={SESSION_ID}&c={cohort}&w={workerId}&keep={other}",
    )
    browser = browsers()
    link_then_join(browser, "prolific", {**PROLIFIC, "cohort": "b", "utm_source": "mail"})
    joined = participant_row(app, "prolific")
    assert joined.platform == {**PROLIFIC, "cohort": "b"}  # utm_source is not kept
    assert joined.external_id == "5f1a2b3c4d"

    move_to_end(app, "prolific")
    page = browser.get("/s/prolific")
    link = html.unescape(
        re.search(r'data-testid="redirect"', page.text)
        and re.search(r'<a class="button primary" href="([^"]*)"', page.text)[1]
    )
    assert link == (
        "https://app.prolific.example/submissions/complete?cc=DONE1"
        "&pid=5f1a2b3c4d&s=se%20ss%2F1&c=b&w=&keep={other}"
    )

    exported = app.state.db.call(tables_for_slug, "prolific")["participants"]
    assert exported[0]["platform"] == {**PROLIFIC, "cohort": "b"}


def test_mturk_parameters_through_the_api(app) -> None:
    from fastapi.testclient import TestClient

    add_study(app, "mturk", redirect_url="https://www.mturk.example/submit?a={assignmentId}")
    client = TestClient(app)
    joined = client.post(
        "/api/studies/mturk/participants",
        json={"language": "en", "parameters": {**MTURK, "extra": "x"}},
    )
    assert joined.status_code == 201, joined.text
    row = participant_row(app, "mturk")
    assert row.platform == MTURK
    assert row.external_id == "A1B2C3"


def test_refusing_consent_screens_out_with_the_code_and_redirect(app, browsers) -> None:
    add_study(
        app,
        "screening",
        screen_out_code="NOCONSENT",
        screen_out_url="https://app.prolific.example/complete?cc=NOCONSENT&p={PROLIFIC_PID}",
    )
    browser = browsers()
    consent = link_then_join(browser, "screening", PROLIFIC)
    assert 'data-testid="refuse-consent"' in consent.text
    index = re.search(r'action="/s/screening/pages/(\d+)"', consent.text)[1]
    page = browser.post(f"/s/screening/pages/{index}", data={"consent": "no"})
    assert h1(page) == t("en", "screen_out.title")
    assert 'data-reason="consent_refused"' in page.text
    assert 'data-testid="screen-out-code">NOCONSENT<' in page.text
    refresh = re.search(r'<meta http-equiv="refresh" content="([^"]*)">', page.text)[1]
    assert html.unescape(refresh) == (
        "5;url=https://app.prolific.example/complete?cc=NOCONSENT&p=5f1a2b3c4d"
    )
    row = participant_row(app, "screening")
    assert row.screened_out == "consent_refused" and row.screened_out_at is not None
    assert row.progress == 0
    # A reload shows the same page; the forms take nothing more.
    assert 'data-reason="consent_refused"' in browser.get("/s/screening").text
    again = browser.post(f"/s/screening/pages/{index}", data={"consent": "yes"})
    assert 'data-reason="consent_refused"' in again.text
    assert participant_row(app, "screening").progress == 0


def test_without_a_screen_out_consent_cannot_be_refused_only_not_given(app, browsers) -> None:
    add_study(app, "no-screening")
    browser = browsers()
    consent = link_then_join(browser, "no-screening", {})
    assert "refuse-consent" not in consent.text
    index = re.search(r'action="/s/no-screening/pages/(\d+)"', consent.text)[1]
    page = browser.post(f"/s/no-screening/pages/{index}", data={"consent": "no"})
    assert t("en", "consent.must_agree") in html.unescape(page.text)
    assert participant_row(app, "no-screening").screened_out is None


def test_the_api_screens_out_a_refused_consent(app) -> None:
    from fastapi.testclient import TestClient

    add_study(app, "api-screening", screen_out_code="NOPE")
    client = TestClient(app)
    token = client.post("/api/studies/api-screening/participants", json={}).json()["token"]
    headers = {"Authorization": f"Bearer {token}"}
    refused = client.post(
        "/api/participant/pages/0", json={"answers": {"consent": False}}, headers=headers
    )
    assert refused.status_code == 200, refused.text
    assert refused.json()["screened_out"] == "consent_refused"
    later = client.post(
        "/api/participant/pages/0", json={"answers": {"consent": True}}, headers=headers
    )
    assert later.status_code == 409 and later.json()["detail"]["code"] == "screened_out"
