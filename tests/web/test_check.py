"""The pre-session check in real Chromium, in English and in German: after the consent the check
page measures the connection and the display, paints its test frames, says the participant may
go on, and the demographics and instructions lead to the training page; the figures the check
measured are stored with the participant. A check that fails screens the participant out with
the figure and the limit in their language and the study's screen-out code. Screenshots under
``artifacts/screenshots/check-*``.
"""

from __future__ import annotations

from typing import Any

import pytest
from sqlalchemy import select

from server.db.models import Participant
from server.i18n import t
from server.participants.check import CheckRecord
from server.studies.service import create_study
from server.studies.spec import StudySpec
from tests.server.conftest import DEMOGRAPHICS, fast_condition
from tests.web.browsing import TIMEOUT, Flow, fill_choices, form_title, new_tab

SLUG = "web-check"
STEP_WAIT_MS = 100


@pytest.fixture(scope="module")
def study(web_server: Any) -> str:
    """A one-condition study with a lenient check (a busy test machine passes it)."""
    spec = StudySpec(
        slug=SLUG,
        name="Check",
        condition_order="fixed",
        conditions=[fast_condition(step_wait_ms=STEP_WAIT_MS, countdown_s=30.0)],
        check={
            "enabled": True,
            "seconds": 2.0,
            "max_rtt_ms": 1000.0,
            "max_jitter_ms": 500.0,
            "min_refresh_hz": 1.0,
            "max_late_frames_percent": 100.0,
        },
        evaluation={"episodes": 0},
    )
    web_server.db.call(create_study, spec)
    return SLUG


def to_the_check(page: Any, flow: Flow, link: str, lang: str) -> None:
    """From the study link through the language, the consent and the code to the check page."""
    page.goto(link)
    page.get_by_test_id(f"language-{lang}").click()
    flow.heading(t(lang, "consent.title"))
    page.locator("input[name=consent]").check()
    flow.submit()
    flow.heading(t(lang, "code.title"))
    flow.submit()
    flow.heading(t(lang, "check.title"))


@pytest.mark.parametrize("lang", ["en", "de"])
def test_the_check_page_leads_to_the_training_with_the_figures_stored(
    web_server: Any, browser: Any, study: str, lang: str
) -> None:
    page = new_tab(browser, lang)
    flow = Flow(page, lang, prefix=f"check-{lang}")
    console: list[str] = []
    page.on("console", lambda message: console.append(message.text))
    page.on("pageerror", lambda error: console.append(str(error)))
    to_the_check(page, flow, f"{web_server.url}/s/{SLUG}?pid=CHECK-{lang}", lang)
    assert t(lang, "check.intro") in page.inner_text("main")
    status = page.get_by_test_id("check-status")
    try:
        status.filter(has_text=t(lang, "check.passed")).wait_for(timeout=TIMEOUT)
    except Exception as err:
        raise AssertionError(f"the check page says {status.inner_text()!r}; {console}") from err
    flow.shot("passed")
    page.get_by_test_id("check-continue").click()

    flow.heading(form_title("demographics", lang))
    fill_choices(page, DEMOGRAPHICS)
    flow.submit()
    flow.heading(t(lang, "instructions.title"))
    flow.submit()
    page.locator("#training").wait_for(timeout=TIMEOUT)
    page.get_by_test_id("hud-run").filter(has_text=t(lang, "training.run", i=1, n=1)).wait_for(
        timeout=TIMEOUT
    )
    flow.shot("training")
    page.context.close()

    def load(session: Any) -> Participant:
        found = session.scalar(
            select(Participant).where(Participant.external_id == f"CHECK-{lang}")
        )
        session.expunge(found)
        return found

    participant = web_server.db.call(load)
    assert participant.screened_out is None
    assert participant.progress == 4  # consent, check, demographics, instructions: training
    record = CheckRecord.from_json(participant.pre_check)
    assert record.state == "passed"
    figures = record.figures
    assert figures is not None
    assert figures.frames_due == 20  # 2 s of 100 ms steps
    assert 0 < figures.frames_painted <= 20
    assert figures.rtt_p50_ms is not None and 0 < figures.rtt_p50_ms < 1000
    assert figures.pongs > 10
    # The browser's clock is this machine's: the offset is within the round trip.
    assert figures.clock_offset_ms is not None and abs(figures.clock_offset_ms) < 100
    assert figures.refresh_hz is not None and 1 <= figures.refresh_hz <= 1000
    # The page's own pings: answered by the server, reported with the page's figures.
    assert figures.page_rtt_p50_ms is not None and figures.page_rtt_p50_ms < 1000
    assert figures.page_clock_offset_ms is not None and abs(figures.page_clock_offset_ms) < 100


STRICT = "web-check-strict"


def test_a_check_that_fails_screens_the_participant_out_with_the_figures_in_german(
    web_server: Any, browser: Any
) -> None:
    # No display refreshes 1000 times a second: the check fails on the refresh rate alone.
    spec = StudySpec(
        slug=STRICT,
        name="Strict check",
        condition_order="fixed",
        conditions=[fast_condition(step_wait_ms=STEP_WAIT_MS)],
        check={
            "enabled": True,
            "seconds": 1.0,
            "max_rtt_ms": 1000.0,
            "max_jitter_ms": 500.0,
            "min_refresh_hz": 1000.0,
            "max_late_frames_percent": 100.0,
        },
        screen_out_code="NOFIT7",
        evaluation={"episodes": 0},
    )
    web_server.db.call(create_study, spec)
    lang = "de"
    page = new_tab(browser, lang)
    flow = Flow(page, lang, prefix="check-failed")
    to_the_check(page, flow, f"{web_server.url}/s/{STRICT}?pid=STRICT-{lang}", lang)
    # The check measures, then the page becomes the screen-out, which says why.
    page.get_by_test_id("check-failed").wait_for(timeout=TIMEOUT)
    flow.shot("screened-out")

    def load(session: Any) -> Participant:
        found = session.scalar(
            select(Participant).where(Participant.external_id == f"STRICT-{lang}")
        )
        session.expunge(found)
        return found

    participant = web_server.db.call(load)
    assert participant.screened_out == "connection"
    record = CheckRecord.from_json(participant.pre_check)
    assert record.state == "failed" and record.failed == ("refresh",)
    refresh = record.figures.refresh_hz
    assert refresh is not None and 1 <= refresh < 1000
    shown = page.get_by_test_id("check-failed").inner_text()
    assert t(lang, "check.failed") in shown
    # The figure the page measured and the study's limit, in the participant's language.
    assert t(lang, "check.failed_refresh", value=f"{refresh:.0f}", limit="1000") in shown
    main = page.inner_text("main")
    assert t(lang, "screen_out.code") in main and "NOFIT7" in main
    # The participant has left the study's steps: the header names the study, not a step.
    assert page.get_by_test_id("study-title").is_visible()
    assert page.get_by_test_id("progress").count() == 0
    assert "Schritt" not in page.inner_text("header")
    page.context.close()
