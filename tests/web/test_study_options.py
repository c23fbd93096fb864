"""A study with its own texts and end in real Chromium: its consent text and demographics, a
Lunar Lander run whose outcome the page shows, a dropped connection, the completion code and the
redirect; then the pages of a full and of a closed study.

Each participant's pages are saved as screenshots under ``artifacts/screenshots/options-*``.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import quote

import pytest
from sqlalchemy import select

from server.db.models import Episode, Participant, QuestionnaireResponse, Step, TrainingRun
from server.i18n import t
from server.participants.service import create_participant, give_consent
from server.studies.service import create_study, get_study
from server.studies.spec import ConditionSpec, StudySpec
from tests.web.browsing import TIMEOUT, Flow, new_tab

SLUG = "web-options"
CONSENT = {
    "en": "The lab of <Example> asks you to land a spaceship.\n\nYou may stop at any time.",
    "de": "Das Labor <Beispiel> bittet Sie, ein Raumschiff zu landen.\n\n"
    "Sie können jederzeit aufhören.",
}
DEMOGRAPHICS = {
    "id": "pilots",
    "languages": ["en", "de"],
    "title": {"en": "About your flying", "de": "Über Ihr Fliegen"},
    "questions": [
        {
            "id": "flown",
            "kind": "choice",
            "label": {"en": "Have you flown a plane?", "de": "Sind Sie schon geflogen?"},
            "options": [
                {"value": "yes", "label": {"en": "yes", "de": "ja"}},
                {"value": "no", "label": {"en": "no", "de": "nein"}},
            ],
        },
        {
            "id": "games",
            "kind": "number",
            "label": {"en": "Hours of games a week", "de": "Stunden Spiele pro Woche"},
            "min": 0,
            "max": 80,
            "integer": True,
        },
    ],
}
COMPLETION = "LANDED-42"

RECORD_SOCKETS = """
(() => {
  // The page's sockets, so that the test can drop one, and every text the banner showed.
  const Native = window.WebSocket;
  window.__sockets = [];
  window.WebSocket = class extends Native {
    constructor(...args) {
      super(...args);
      window.__sockets.push(this);
    }
  };
  // Every text the banner and the episode's outcome showed, however briefly.
  window.__banners = [];
  window.__outcomes = [];
  const record = (id, into) => {
    const element = document.getElementById(id);
    if (!element) return;
    const seen = () => {
      if (!element.hidden && element.textContent) into.push(element.textContent);
    };
    const what = { childList: true, subtree: true, characterData: true, attributes: true };
    new MutationObserver(seen).observe(element, what);
  };
  document.addEventListener("DOMContentLoaded", () => {
    record("banner", window.__banners);
    record("outcome", window.__outcomes);
  });
})();
"""


def lander(**fields: Any) -> ConditionSpec:
    """A Lunar Lander condition of two short episodes with advice."""
    base = {
        "name": "Lander advice",
        "env": "lunar_lander",
        "algorithm": "advice",
        "interaction": "advice",
        "step_wait_ms": 80,  # the untrained lander comes down within 50-150 steps: 4-12 s
        "episodes_per_run": 2,
        "runs": 1,
        "familiarization": False,
        "countdown_s": 3.0,
        "interaction_limit": None,
    }
    return ConditionSpec(**{**base, **fields})


@pytest.fixture(scope="module")
def study(web_server: Any) -> str:
    """The study with its own consent, demographics, completion code and redirect to ``/``."""
    spec = StudySpec(
        slug=SLUG,
        name="Landing study",
        condition_order="fixed",
        consent=CONSENT,
        questionnaires={"demographics": DEMOGRAPHICS},
        completion_code=COMPLETION,
        redirect_url=f"{web_server.url}/?done={{code}}&pid={{pid}}",
        conditions=[lander()],
    )
    web_server.db.call(create_study, spec)
    return SLUG


def banners(page: Any) -> list[str]:
    return page.evaluate("window.__banners")


def last_shown(page: Any) -> int:
    """The seq of the frame the page painted last."""
    return page.evaluate(
        "Number(Object.entries(sessionStorage).find(([k]) => k.startsWith('coachable-seq-'))[1])"
    )


def wait_until(page: Any, check: Any, what: str, seconds: float = TIMEOUT / 1000) -> None:
    """Wait (on the page's clock, without evaluating strings in it) until ``check()`` holds."""
    for _ in range(round(seconds * 10)):
        if check():
            return
        page.wait_for_timeout(100)
    raise AssertionError(f"the page never showed {what}")


def train_with_a_dropped_connection(flow: Flow) -> dict[str, Any]:
    """Episode 1 to its end (the outcome read off the page), episode 2 through a dropped socket."""
    page, lang = flow.page, flow.lang
    flow.hud("hud-episode", t(lang, "training.episode", i=1, n=2))
    flow.episode_running()
    page.keyboard.press("ArrowDown")
    page.get_by_text(t(lang, "training.sent_advice", action="")).first.wait_for()
    # The lander comes down, crashed or at rest, within 50-150 steps; the outcome stays up
    # for the countdown only, which a busy machine may not give the test the time to see.
    wait_until(page, lambda: page.evaluate("window.__outcomes.length") > 0, "an outcome", 120)
    flow.shot("training-outcome")
    shown_outcome = page.evaluate("window.__outcomes[0]").strip()

    flow.hud("hud-episode", t(lang, "training.episode", i=2, n=2))
    flow.episode_running()
    dropped_at = last_shown(page)
    page.evaluate("window.__sockets.at(-1).close()")  # the network goes, the page stays
    flow.shot("training-reconnecting")
    wait_until(page, lambda: t(lang, "training.reconnected") in banners(page), "the reconnection")
    wait_until(page, lambda: last_shown(page) > dropped_at + 2, "frames after the drop")
    return {
        "outcome": shown_outcome,
        "dropped_at": dropped_at,
        "banners": banners(page),
        "sockets": page.evaluate("window.__sockets.length"),
    }


def go_through(browser: Any, base_url: str, lang: str, pid: str) -> dict[str, Any]:
    """The whole study in ``lang``; what the page showed along the way."""
    page = new_tab(browser, lang)
    page.context.add_init_script(RECORD_SOCKETS)
    flow = Flow(page, lang, prefix=f"options-{lang}")
    page.goto(f"{base_url}/s/{SLUG}?pid={quote(pid)}")
    flow.heading(t(lang, "language.title"))
    page.get_by_test_id(f"language-{lang}").click()

    flow.heading(t(lang, "consent.title"))
    own = page.get_by_test_id("consent-text").inner_text()
    # The study's paragraphs as written, the <...> as text.
    assert [p.strip() for p in own.split("\n") if p.strip()] == [
        p.strip() for p in CONSENT[lang].split("\n\n")
    ]
    assert t(lang, "consent.data") not in page.inner_text("main")
    flow.shot("consent")
    page.locator("input[name=consent]").check()
    flow.submit()

    flow.heading(t(lang, "code.title"))
    code = page.get_by_test_id("id-code").inner_text().strip()
    flow.shot("code")
    flow.submit()

    flow.heading(DEMOGRAPHICS["title"][lang])
    page.locator("#in-games").fill("200")
    flow.submit()
    assert page.locator(".field-error").count() == 2
    assert t(lang, "form.errors.too_large", max="80") in page.inner_text("main")
    flow.shot("demographics")
    page.locator('input[name="flown"][value="no"]').check()
    page.locator("#in-games").fill("7")
    flow.submit()

    flow.heading(t(lang, "instructions.title"))
    assert t(lang, "instructions.lunar_lander.advice") in page.inner_text("main")
    flow.shot("instructions")
    flow.submit()
    seen = train_with_a_dropped_connection(flow)

    flow.heading(t(lang, "impression.title"), timeout=120_000)  # episode 2 comes down
    flow.shot("impression")
    page.locator("#in-impression").fill(f"{lang}: it fell")
    flow.submit()

    flow.heading(t(lang, "done.title"))
    assert page.get_by_test_id("completion-code").inner_text().strip() == COMPLETION
    assert page.get_by_test_id("id-code").inner_text().strip() == code
    assert t(lang, "done.redirect") in page.inner_text("main")
    flow.shot("done")
    target = f"{base_url}/?done={code}&pid={quote(pid, safe='')}"
    assert page.get_by_test_id("redirect").get_attribute("href") == target
    page.wait_for_url(target, timeout=TIMEOUT)  # on its own, after a few seconds
    flow.shot("redirected")
    page.context.close()
    return {"code": code, **seen}


def stored(db: Any, code: str) -> dict[str, Any]:
    """What the database holds of the participant with ``code``."""

    def load(session: Any) -> dict[str, Any]:
        found = session.scalar(select(Participant).where(Participant.code == code))
        responses = session.scalars(
            select(QuestionnaireResponse)
            .where(QuestionnaireResponse.participant_id == found.id)
            .order_by(QuestionnaireResponse.page)
        ).all()
        (run,) = session.scalars(
            select(TrainingRun).where(TrainingRun.participant_id == found.id)
        ).all()
        episodes = session.scalars(
            select(Episode).where(Episode.run_id == run.id).order_by(Episode.index)
        ).all()
        steps = {
            e.index: [
                (s.index, s.frame_seq)
                for s in session.scalars(
                    select(Step).where(Step.episode_id == e.id).order_by(Step.index)
                )
            ]
            for e in episodes
        }
        return {
            "external_id": found.external_id,
            "finished": found.finished_at is not None,
            "responses": [(r.name, r.answers) for r in responses],
            "run": run.status,
            "episodes": [
                {
                    "number": e.number,
                    "outcome": e.outcome,
                    "success": e.success,
                    "steps": e.steps,
                    "pauses": e.pauses,
                }
                for e in episodes
            ],
            "steps": steps,
        }

    return db.call(load)


@pytest.mark.parametrize("lang", ["en", "de"])
def test_a_study_with_its_own_texts_a_lander_run_and_a_dropped_connection(
    web_server: Any, browser: Any, study: str, lang: str
) -> None:
    pid = f"PLATFORM {lang}/ä&1"
    seen = go_through(browser, web_server.url, lang, pid)
    data = stored(web_server.db, seen["code"])

    assert data["external_id"] == pid and data["finished"]
    assert data["responses"] == [
        ("consent", {"consent": True}),
        ("demographics", {"flown": "no", "games": 7}),
        ("impression", {"impression": f"{lang}: it fell"}),
    ]
    assert data["run"] == "completed"
    first, second = data["episodes"]
    # The page said what the stored episode says: the lander landed or it did not.
    assert first["outcome"] == "terminated"
    said = "training.success" if first["success"] else "training.failure"
    assert seen["outcome"] == t(lang, said)

    # The socket dropped in episode 2, the page said so, reconnected and the episode went on
    # where it was: one episode, paused once, its steps without a gap.
    assert t(lang, "training.connection_lost") in seen["banners"]
    assert seen["banners"].index(t(lang, "training.connection_lost")) < seen["banners"].index(
        t(lang, "training.reconnected")
    )
    assert seen["sockets"] >= 2  # a new socket in the same page: no reload
    assert len(data["episodes"]) == 2 and second["number"] == 2
    assert second["outcome"] in ("terminated", "truncated") and second["pauses"] >= 1
    steps = data["steps"][1]
    assert [index for index, _ in steps] == list(range(second["steps"]))
    frames = [seq for _, seq in steps]
    assert any(seq <= seen["dropped_at"] for seq in frames)
    assert any(seq > seen["dropped_at"] + 2 for seq in frames)


@pytest.mark.parametrize("lang", ["en", "de"])
def test_a_full_and_a_closed_study_say_so_to_new_visitors(
    web_server: Any, browser: Any, lang: str
) -> None:
    full, closed = f"web-full-{lang}", f"web-closed-{lang}"
    for slug, fields in ((full, {"participant_cap": 1}), (closed, {"is_open": False})):
        spec = StudySpec(slug=slug, name=f"Study {slug}", conditions=[lander()], **fields)
        web_server.db.call(create_study, spec)

    def take_the_place(session: Any) -> None:  # a participant counts once they have consented
        participant, _ = create_participant(session, get_study(session, full), "en")
        give_consent(session, participant, 0)

    web_server.db.call(take_the_place)

    page = new_tab(browser, lang)
    flow = Flow(page, lang, prefix=f"options-{lang}-unavailable")
    for slug, code in ((full, "study_full"), (closed, "study_closed")):
        response = page.goto(f"{web_server.url}/s/{slug}")
        assert response.status == 409
        flow.heading(t(lang, f"unavailable.{code}"))
        assert page.get_by_test_id(code).inner_text() == t(lang, f"errors.{code}")
        flow.shot(code)
    page.context.close()
