"""The study's title and description as participants see them: in their language on every page,
the neutral default without one, never the researcher's name of the study."""

from __future__ import annotations

import html
import re
from typing import Any

import pytest

from server.i18n import t
from server.studies.service import create_study
from server.studies.spec import ConditionSpec, StudySpec
from tests.participants.conftest import CONDITION, GAMES_FORM

TITLE = {"en": "Teaching a car to climb a hill", "de": "Einem Auto das Bergauffahren beibringen"}
DESCRIPTION = {
    "en": "You will help a small car reach a flag.",
    "de": "Sie helfen einem kleinen Auto, eine Fahne zu erreichen.",
}


def add_study(app: Any, slug: str, **fields: Any) -> None:
    """A one-condition study under the researcher's ``name``, with the games form."""
    spec = StudySpec(
        slug=slug,
        condition_order="fixed",
        questionnaires={"demographics": GAMES_FORM},
        conditions=[ConditionSpec(**CONDITION)],
        **fields,
    )
    app.state.db.call(create_study, spec)


def header(page: Any) -> str:
    """The title in the page's header bar."""
    found = re.search(r'data-testid="study-title">(.*?)</span>', page.text, re.S)
    assert found, "the page has no header title"
    return html.unescape(found.group(1)).strip()


def tab_title(page: Any) -> str:
    return html.unescape(re.search(r"<title>(.*?)</title>", page.text, re.S).group(1)).strip()


def pages_of_the_flow(browser: Any, slug: str, lang: str) -> dict[str, Any]:
    """Language choice, consent, the study's form, instructions and training, as shown."""
    shown = {"language": browser.get(f"/s/{slug}")}
    shown["consent"] = browser.post(f"/s/{slug}/join", data={"language": lang, "pid": ""})
    browser.post(f"/s/{slug}/pages/0", data={"consent": "yes"})
    shown["form"] = browser.post(f"/s/{slug}/pages/0/code")
    shown["instructions"] = browser.post(f"/s/{slug}/pages/1", data={"hours": "3"})
    shown["training"] = browser.post(f"/s/{slug}/pages/2", data={})
    return shown


def test_a_german_participant_sees_the_german_title_on_every_page(app, browsers) -> None:
    add_study(
        app,
        "titled",
        name="MC (2): Advice vs TAMER",
        title=TITLE,
        description=DESCRIPTION,
    )
    shown = pages_of_the_flow(browsers("de"), "titled", "de")
    assert t("de", "training.title") in shown["training"].text
    assert "Über Ihre Spiele" in shown["form"].text
    assert t("de", "instructions.title") in shown["instructions"].text
    for page, response in shown.items():
        assert response.status_code == 200, page
        assert header(response) == TITLE["de"], page
        assert tab_title(response).endswith(TITLE["de"]), page
        assert "Advice vs TAMER" not in response.text, f"{page} shows the researcher's name"
        assert TITLE["en"] not in response.text, page
    assert DESCRIPTION["de"] in html.unescape(shown["language"].text)


@pytest.mark.parametrize("lang", ["en", "de"])
def test_a_study_without_a_title_shows_the_neutral_one_not_its_name(app, browsers, lang) -> None:
    slug = f"untitled-{lang}"
    add_study(
        app,
        slug,
        name="Mountain Car (2): advice or feedback",
        description="Advice against TAMER within participants (thesis 5.3.2).",
    )
    shown = pages_of_the_flow(browsers(lang), slug, lang)
    for page, response in shown.items():
        assert header(response) == t(lang, "app.study_title"), page
        assert tab_title(response).endswith(t(lang, "app.study_title")), page
        assert "Mountain Car (2)" not in response.text, f"{page} shows the researcher's name"
        assert "within participants" not in response.text, "the researcher's note stays theirs"
