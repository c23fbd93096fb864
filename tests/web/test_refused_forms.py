"""A refused submission in real Chromium: it comes back as a page of its own (a redirect), so Back
never offers to send the form again, and what was typed is still there."""

from __future__ import annotations

from typing import Any

from server.i18n import t
from server.studies.service import create_study
from server.studies.spec import StudySpec
from tests.server.conftest import fast_condition
from tests.web.browsing import new_tab

SLUG = "web-refused"
STORY_FORM = {
    "id": "story",
    "languages": ["en", "de"],
    "title": {"en": "Your story", "de": "Ihre Geschichte"},
    "questions": [
        {
            "id": "story",
            "kind": "text",
            "multiline": True,
            "max_length": 5000,
            "label": {"en": "Tell us", "de": "Erzählen Sie"},
        },
        {
            "id": "hours",
            "kind": "number",
            "required": True,
            "label": {"en": "Hours of games a week", "de": "Stunden Spiele pro Woche"},
            "min": 0,
            "max": 80,
        },
    ],
}


def test_back_after_a_refused_consent_and_a_refused_form_sends_nothing_again(
    web_server: Any, browser: Any
) -> None:
    spec = StudySpec(
        slug=SLUG,
        name=SLUG,
        condition_order="fixed",
        conditions=[fast_condition()],
        questionnaires={"demographics": STORY_FORM},
    )
    web_server.db.call(create_study, spec)
    page = new_tab(browser, "en")
    posts: list[str] = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    page.goto(f"{web_server.url}/s/{SLUG}")
    page.get_by_test_id("language-en").click()
    page.locator("h1").filter(has_text=t("en", "consent.title")).wait_for()

    page.locator("main form button[type=submit]").click()  # without the tick: refused
    page.get_by_role("alert").filter(has_text=t("en", "consent.must_agree")).wait_for()
    page.locator("input[name=consent]").check()
    page.locator("main form button[type=submit]").click()
    page.locator("h1").filter(has_text=t("en", "code.title")).wait_for()
    sent = len(posts)
    response = page.go_back()
    # A GET of the study link (which shows the current page), not "Confirm Form Resubmission".
    assert response is not None and response.request.method == "GET" and response.ok
    page.locator("h1").filter(has_text=t("en", "code.title")).wait_for()
    assert len(posts) == sent
    page.go_forward()
    page.locator("main form button[type=submit]").click()  # the code is noted

    page.locator("h1").filter(has_text="Your story").wait_for()
    story = "A long story. " * 250  # 3500 characters: more than a cookie holds
    page.locator("textarea[name=story]").fill(story)
    page.locator("input[name=hours]").fill("many")
    page.locator("main form button[type=submit]").click()
    page.get_by_role("alert").wait_for()
    assert t("en", "form.errors.not_a_number") in page.locator("main").inner_text()
    # What was typed is where it was, the long text included.
    assert page.locator("input[name=hours]").input_value() == "many"
    assert page.locator("textarea[name=story]").input_value() == story
    sent = len(posts)
    response = page.go_back()
    assert response is not None and response.request.method == "GET" and response.ok
    assert len(posts) == sent
    page.context.close()
