"""The participant pages over HTTP: the ID code as a step of the server's, a study's own consent
text and forms, the completion code and the redirect at the end."""

from __future__ import annotations

import html
import re
from typing import Any

from sqlalchemy import select

from server.db.models import Participant, QuestionnaireResponse, Study
from server.i18n import t
from server.participants.pages import REDIRECT_DELAY_S
from server.participants.service import participant_pages
from tests.participants.conftest import GAMES_FORM, add_study

CONSENT = {
    "en": "We study <how> people teach.\n\nYou may stop at any time.",
    "de": "Wir untersuchen, wie Menschen <lehren>.\n\nSie können jederzeit aufhören.",
}


def join(browser: Any, slug: str, lang: str = "en", pid: str = "") -> Any:
    """Choose ``lang`` on the study link; the page the participant lands on."""
    return browser.post(f"/s/{slug}/join", data={"language": lang, "pid": pid})


def stored(app: Any, slug: str) -> list[dict[str, Any]]:
    """The participants of ``slug`` in joining order: code, progress, answers by page."""

    def load(session: Any) -> list[dict[str, Any]]:
        study = session.scalar(select(Study).where(Study.slug == slug))
        rows = []
        for found in session.scalars(
            select(Participant).where(Participant.study_id == study.id).order_by(Participant.id)
        ):
            responses = session.scalars(
                select(QuestionnaireResponse).where(
                    QuestionnaireResponse.participant_id == found.id
                )
            )
            rows.append(
                {
                    "code": found.code,
                    "external_id": found.external_id,
                    "progress": found.progress,
                    "answers": {r.page: (r.name, r.answers) for r in responses},
                }
            )
        return rows

    return app.state.db.call(load)


def move_to_end(app: Any, slug: str) -> None:
    """Put every participant of ``slug`` on the thank-you page (as the training would)."""

    def move(session: Any) -> None:
        study = session.scalar(select(Study).where(Study.slug == slug))
        for found in session.scalars(select(Participant).where(Participant.study_id == study.id)):
            found.progress = len(participant_pages(found)) - 1

    app.state.db.call(move)


def h1(page: Any) -> str:
    return html.unescape(re.search(r"<h1[^>]*>(.*?)</h1>", page.text, re.S).group(1)).strip()


# -- the ID code -------------------------------------------------------------------------------


def test_the_id_code_comes_after_the_consent_and_the_server_remembers_it_was_noted(
    app, browsers
) -> None:
    add_study(app, "code-step")
    browser = browsers()
    consent = join(browser, "code-step")
    assert h1(consent) == t("en", "consent.title")

    # Noting a code before consenting changes nothing.
    assert h1(browser.post("/s/code-step/pages/0/code")) == t("en", "consent.title")
    code_page = browser.post("/s/code-step/pages/0", data={"consent": "yes"})
    (joined,) = stored(app, "code-step")
    assert h1(code_page) == t("en", "code.title")
    assert f'data-testid="id-code">{joined["code"]}<' in code_page.text
    assert joined["progress"] == 0 and joined["answers"] == {0: ("consent", {"consent": True})}

    # A reload, or the consent sent again, shows the same code: it is the server's step.
    again = browser.get("/s/code-step")
    assert h1(again) == t("en", "code.title") and joined["code"] in again.text
    assert h1(browser.post("/s/code-step/pages/0", data={"consent": "yes"})) == t(
        "en", "code.title"
    )
    assert len(stored(app, "code-step")[0]["answers"]) == 1

    demographics = browser.post("/s/code-step/pages/0/code")
    assert h1(demographics) == "About you"
    assert stored(app, "code-step")[0]["progress"] == 1
    # Once noted, neither a reload nor the code form sent twice brings the code back.
    assert h1(browser.get("/s/code-step")) == "About you"
    assert h1(browser.post("/s/code-step/pages/0/code")) == "About you"
    assert stored(app, "code-step")[0]["progress"] == 1


def test_a_consent_without_the_tick_stays_on_the_consent_with_a_message(app, browsers) -> None:
    add_study(app, "no-tick")
    browser = browsers("de")
    join(browser, "no-tick", "de")
    refused = browser.post("/s/no-tick/pages/0", data={})
    # A redirect to the page, not a page in answer to the POST: Back never sends it again.
    assert [r.status_code for r in refused.history] == [303]
    assert refused.status_code == 200 and refused.request.method == "GET"
    assert t("de", "consent.must_agree") in html.unescape(refused.text)
    assert stored(app, "no-tick")[0]["answers"] == {}
    # The message was for that moment: a reload shows the page without it.
    assert t("de", "consent.must_agree") not in html.unescape(browser.get("/s/no-tick").text)


# -- a study's own texts and forms -------------------------------------------------------------


def test_a_study_shows_its_own_consent_text_escaped_in_paragraphs(app, browsers) -> None:
    add_study(app, "own-consent", consent=CONSENT)
    for lang, first, second in (
        ("en", "We study &lt;how&gt; people teach.", "You may stop at any time."),
        ("de", "Wir untersuchen, wie Menschen &lt;lehren&gt;.", "Sie können jederzeit aufhören."),
    ):
        page = join(browsers(lang), "own-consent", lang)
        assert f"<p>{first}</p><p>{second}</p>" in page.text
        assert t(lang, "consent.data") not in html.unescape(page.text)
        assert t(lang, "consent.agree") in html.unescape(page.text)


def test_without_its_own_consent_a_study_shows_the_thesis_text(app, browsers) -> None:
    add_study(app, "thesis-consent")
    page = html.unescape(join(browsers("de"), "thesis-consent", "de").text)
    for key in ("thanks", "about", "data", "anonymous", "recorded", "voluntary"):
        assert t("de", f"consent.{key}") in page


def test_a_study_asks_its_own_demographics_and_checks_them(app, browsers) -> None:
    add_study(app, "own-form", questionnaires={"demographics": GAMES_FORM})
    browser = browsers("de")
    join(browser, "own-form", "de")
    browser.post("/s/own-form/pages/0", data={"consent": "yes"})
    form = browser.post("/s/own-form/pages/0/code")
    assert h1(form) == "Über Ihre Spiele"
    assert "Stunden Videospiele pro Woche" in form.text and 'name="gender"' not in form.text

    refused = browser.post("/s/own-form/pages/1", data={"hours": "101"})
    assert [r.status_code for r in refused.history] == [303] and refused.status_code == 200
    assert t("de", "form.errors.too_large", max="100") in html.unescape(refused.text)
    assert 'name="hours" type="text" inputmode="decimal" value="101"' in refused.text  # kept
    again = browser.get("/s/own-form")
    assert t("de", "form.errors.too_large", max="100") not in html.unescape(again.text)
    assert 'value="101"' not in again.text
    instructions = browser.post("/s/own-form/pages/1", data={"hours": "12"})
    assert h1(instructions).startswith(t("de", "instructions.title"))
    assert stored(app, "own-form")[0]["answers"][1] == ("demographics", {"hours": 12})


def test_a_study_may_name_a_shipped_form_for_the_impression(app, browsers) -> None:
    add_study(app, "named-form", questionnaires={"impression": "demographics"})
    browser = browsers()
    join(browser, "named-form")
    browser.post("/s/named-form/pages/0", data={"consent": "yes"})
    browser.post("/s/named-form/pages/0/code")

    def to_impression(session: Any) -> None:
        study = session.scalar(select(Study).where(Study.slug == "named-form"))
        found = session.scalar(select(Participant).where(Participant.study_id == study.id))
        found.progress = 4  # consent, demographics, instructions, training: the impression

    app.state.db.call(to_impression)
    assert h1(browser.get("/s/named-form")) == "About you"


# -- the end -----------------------------------------------------------------------------------


def test_the_end_shows_the_completion_code_and_redirects_with_code_and_pid_filled_in(
    app, browsers
) -> None:
    add_study(
        app,
        "with-return",
        completion_code="C0MPL3TE",
        redirect_url="https://platform.example/return?c={code}&p={pid}&again={code}",
    )
    browser = browsers()
    join(browser, "with-return", pid="id 7&x=1/ü")
    move_to_end(app, "with-return")
    (joined,) = stored(app, "with-return")
    assert joined["external_id"] == "id 7&x=1/ü"
    page = browser.get("/s/with-return")
    assert h1(page) == t("en", "done.title")
    assert 'data-testid="completion-code">C0MPL3TE<' in page.text
    assert f'data-testid="id-code">{joined["code"]}<' in page.text

    code = joined["code"]
    target = f"https://platform.example/return?c={code}&p=id%207%26x%3D1%2F%C3%BC&again={code}"
    refresh = re.search(r'<meta http-equiv="refresh" content="([^"]*)">', page.text).group(1)
    assert html.unescape(refresh) == f"{REDIRECT_DELAY_S};url={target}"
    link = re.search(r'<a class="button primary" href="([^"]*)"', page.text).group(1)
    assert html.unescape(link) == target
    assert t("en", "done.redirect") in page.text
    assert "<script>" not in page.text  # the page's policy allows no inline script


def test_without_completion_code_and_redirect_the_end_reminds_of_the_id_code(app, browsers) -> None:
    add_study(app, "plain-end")
    browser = browsers("de")
    join(browser, "plain-end", "de")
    move_to_end(app, "plain-end")
    page = browser.get("/s/plain-end")
    (joined,) = stored(app, "plain-end")
    assert f'data-testid="id-code">{joined["code"]}<' in page.text
    assert "completion-code" not in page.text and "http-equiv" not in page.text
    assert t("de", "done.close") in html.unescape(page.text)


def test_an_empty_pid_fills_in_as_nothing(app, browsers) -> None:
    add_study(app, "no-pid", redirect_url="https://platform.example/r?pid={pid}&code={code}")
    browser = browsers()
    join(browser, "no-pid")
    move_to_end(app, "no-pid")
    code = stored(app, "no-pid")[0]["code"]
    page = browser.get("/s/no-pid")
    link = re.search(r'href="(https://platform[^"]*)"', page.text).group(1)
    assert html.unescape(link) == f"https://platform.example/r?pid=&code={code}"


# -- a link that takes no one ------------------------------------------------------------------


def test_a_closed_study_says_so_in_the_visitors_language_and_participants_still_resume(
    app, browsers
) -> None:
    add_study(app, "closing")
    joined = browsers("de")
    join(joined, "closing", "de")

    def close(session: Any) -> None:
        session.scalar(select(Study).where(Study.slug == "closing")).is_open = False

    app.state.db.call(close)
    closed = browsers("de-DE,de;q=0.9").get("/s/closing")
    assert closed.status_code == 409
    assert h1(closed) == t("de", "unavailable.study_closed")
    assert t("de", "errors.study_closed") in html.unescape(closed.text)
    assert h1(joined.get("/s/closing")) == t("de", "consent.title")

    unknown = browsers("de").get("/s/no-such-study")
    assert unknown.status_code == 404 and h1(unknown) == t("de", "unavailable.unknown_study")


def test_form_bodies_that_are_not_utf8_or_hold_nul_are_taken_without_a_server_error(
    app, browsers
) -> None:
    add_study(app, "raw-bytes")
    browser = browsers()
    headers = {"Content-Type": "application/x-www-form-urlencoded"}
    joined = browser.post(
        "/s/raw-bytes/join", content=b"language=en&pid=\xff\xfe%00lab\x00-7", headers=headers
    )
    assert joined.status_code == 200 and h1(joined) == t("en", "consent.title")
    (participant,) = stored(app, "raw-bytes")
    assert participant["external_id"] == "\ufffd\ufffdlab-7"
    page = browser.post("/s/raw-bytes/pages/0", content=b"consent=\xffyes", headers=headers)
    assert page.history[0].status_code == 303 and h1(page) == t("en", "consent.title")
    assert t("en", "consent.must_agree") in html.unescape(page.text)  # not agreed
    assert stored(app, "raw-bytes")[0]["progress"] == 0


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
        {**GAMES_FORM["questions"][0], "required": True},
    ],
}


def test_a_refused_form_comes_back_with_the_answers_a_cookie_holds(app, browsers) -> None:
    add_study(app, "long-answers", questionnaires={"demographics": STORY_FORM})
    browser = browsers()
    join(browser, "long-answers")
    browser.post("/s/long-answers/pages/0", data={"consent": "yes"})
    browser.post("/s/long-answers/pages/0/code")
    short = browser.post("/s/long-answers/pages/1", data={"story": "Once <upon>", "hours": "x"})
    assert short.history[0].status_code == 303
    assert t("en", "form.errors.not_a_number") in html.unescape(short.text)
    assert "Once &lt;upon&gt;</textarea>" in short.text and 'value="x"' in short.text
    # Too long for a cookie: the message and the short answer come back, the long text stays
    # with the page's script (web/static/forms.js, tested in Chromium).
    long = browser.post("/s/long-answers/pages/1", data={"story": "ä" * 3000, "hours": "x"})
    assert long.history[0].status_code == 303
    assert t("en", "form.errors.not_a_number") in html.unescape(long.text)
    assert 'value="x"' in long.text and "ääää" not in long.text
    assert stored(app, "long-answers")[0]["progress"] == 1


# -- what every page has -----------------------------------------------------------------------


def test_every_page_links_a_favicon_that_exists_and_head_is_answered_where_get_is(
    app, browsers
) -> None:
    add_study(app, "head-and-icon")
    browser = browsers()
    page = browser.get("/s/head-and-icon")
    assert '<link rel="icon" href="/static/favicon.svg"' in page.text
    icon = browser.get("/static/favicon.svg")
    assert icon.status_code == 200 and icon.text.startswith("<svg")
    for url in ("/", "/s/head-and-icon", "/static/favicon.svg", "/admin/login"):
        head = browser.runner.run(browser.client.head(url))
        get = browser.runner.run(browser.client.get(url))
        assert head.status_code == get.status_code, url
        assert head.content == b"", url


def test_the_required_hint_only_on_a_form_with_required_questions(app, browsers) -> None:
    hours = {**GAMES_FORM["questions"][0], "required": False}
    optional = {**GAMES_FORM, "id": "optional_games", "questions": [hours]}
    add_study(app, "no-required", questionnaires={"demographics": optional})
    add_study(app, "required", questionnaires={"demographics": "demographics"})
    for slug, shown in (("no-required", False), ("required", True)):
        browser = browsers()
        join(browser, slug)
        browser.post(f"/s/{slug}/pages/0", data={"consent": "yes"})
        form = browser.post(f"/s/{slug}/pages/0/code")
        assert (t("en", "form.required_hint") in html.unescape(form.text)) == shown, slug
