"""In real Chromium the Content-Security-Policy blocks nothing the pages use.

A participant's pages up to the questionnaire, the training page with its live socket, and
every page of the dashboard (read from the app's routes) are opened; the browser must report
no violation of the policy, and the results page's charts must keep their colours.
"""

from __future__ import annotations

from typing import Any

import pytest
from sqlalchemy import select

from server.db.models import Episode, Participant, Study, TrainingRun
from server.i18n import t
from tests.admin.conftest import PASSWORD, USERNAME
from tests.admin.seed import seed_study
from tests.security.conftest import STUDY, dashboard_routes, fill_path
from tests.server.conftest import join_training
from tests.web.browsing import TIMEOUT, Flow, new_tab

RESULTS = "csp-results"
"""A finished study with known numbers, for the results page's charts."""
RECORD_VIOLATIONS = """
window.__violations = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.__violations.push(`${e.effectiveDirective} ${e.blockedURI} ${e.sample}`);
});
"""


class Watched:
    """A tab that records every policy violation and every console error it sees."""

    def __init__(self, page: Any) -> None:
        self.page = page
        self.console: list[str] = []
        page.add_init_script(RECORD_VIOLATIONS)
        page.on("console", self._console)

    def _console(self, message: Any) -> None:
        text = message.text
        if "Content Security Policy" in text or "Refused to" in text:
            self.console.append(text)

    def violations(self) -> list[str]:
        """What the policy blocked on the current page so far."""
        return [*self.page.evaluate("window.__violations || []"), *self.console]

    def visit(self, url: str) -> list[str]:
        """Open ``url``; what the policy blocked there."""
        self.console.clear()
        response = self.page.goto(url)
        assert response is not None and response.status == 200, (url, response and response.status)
        self.page.wait_for_load_state("load")
        return self.violations()


@pytest.fixture(scope="module")
def recorded(server: Any) -> dict[str, int]:
    """The finished study's first participant and episode, by id (the dashboard's pages)."""
    seed_study(server.db, RESULTS)

    def first(session: Any) -> dict[str, int]:
        participant, episode = session.execute(
            select(Participant.id, Episode.id)
            .join(TrainingRun, TrainingRun.participant_id == Participant.id)
            .join(Episode, Episode.run_id == TrainingRun.id)
            .join(Study, Study.id == Participant.study_id)
            .where(Study.slug == RESULTS)
            .order_by(Episode.id)
            .limit(1)
        ).one()
        return {"participant_id": participant, "episode_id": episode}

    return server.db.call(first)


def test_the_participants_pages_run_under_the_policy(server, browser):
    tab = Watched(new_tab(browser, "en"))
    flow = Flow(tab.page, "en", prefix="policy")
    blocked = {"language": tab.visit(f"{server.url}/s/{STUDY}?pid=POLICY-1")}
    tab.page.get_by_test_id("language-en").click()
    flow.heading(t("en", "consent.title"))
    tab.page.locator("input[name=consent]").check()
    flow.submit()
    blocked["consent"] = tab.violations()
    flow.heading(t("en", "code.title"))
    flow.submit()
    blocked["code"] = tab.violations()
    tab.page.locator("form.questionnaire").wait_for(timeout=TIMEOUT)
    blocked["questionnaire"] = tab.violations()
    # The stylesheet applies: the page bar is dark, not the browser's default.
    bar = tab.page.locator("header.bar").evaluate("e => getComputedStyle(e).backgroundColor")
    assert bar not in ("rgba(0, 0, 0, 0)", "transparent")

    token = join_training(server.url, STUDY)
    training = Watched(new_tab(browser, "en"))
    training.page.context.add_cookies(
        [{"name": f"coachable-{STUDY}", "value": token, "url": f"{server.url}/s/{STUDY}"}]
    )
    training.visit(f"{server.url}/s/{STUDY}")
    # Frames over the live socket reach the canvas: the HUD counts the episode.
    episode = t("en", "training.episode", i=1, n=1)
    training.page.get_by_test_id("hud-episode").filter(has_text=episode).wait_for(timeout=60_000)
    blocked["training"] = training.violations()
    training.page.context.close()
    tab.page.context.close()
    assert blocked == {page: [] for page in blocked}


def dashboard_pages(server: Any, ids: dict[str, int]) -> list[str]:
    """Every HTML page of the dashboard with its parameters filled in."""
    pages = []
    for method, path, route in dashboard_routes(server.app):
        if method != "GET" or path.startswith("/api/") or "." in path.rsplit("/", 1)[-1]:
            continue
        filled = path.replace("{slug}", RESULTS)
        for name, value in ids.items():
            filled = filled.replace("{" + name + "}", str(value))
        pages.append(fill_path(filled, route))
    return pages


def test_every_dashboard_page_runs_under_the_policy(server, browser, recorded):
    tab = Watched(new_tab(browser, "en"))
    tab.visit(f"{server.url}/admin/login")
    tab.page.get_by_label("Name").fill(USERNAME)
    tab.page.get_by_label("Password").fill(PASSWORD)
    tab.page.get_by_role("button", name="Log in").click()
    tab.page.wait_for_url(f"{server.url}/admin")
    pages = dashboard_pages(server, recorded)
    assert f"/admin/studies/{RESULTS}/results" in pages and "/admin/monitor" in pages
    blocked = {page: tab.visit(server.url + page) for page in pages}
    assert blocked == {page: [] for page in pages}

    tab.visit(f"{server.url}/admin/studies/{RESULTS}/results")
    # matplotlib colours each shape with a style attribute; the policy lets them apply.
    fills = tab.page.locator(".chart svg path[style*='fill: #ffffff']").first.evaluate(
        "e => getComputedStyle(e).fill"
    )
    assert fills == "rgb(255, 255, 255)"
    assert tab.violations() == []
    tab.page.context.close()
