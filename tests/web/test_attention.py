"""The training page's attention signals in real Chromium, in one page session of a study that
asks for fullscreen and pauses while the page is hidden: the fullscreen notice over the training,
which holds it until answered, and going fullscreen and leaving it; losing and regaining focus to
another tab; an idle span without input; and hiding the page, which pauses the episode until it
is shown again. Each is stored with browser and server times and credited to its episode, whose
hidden, idle and paused seconds are the spans between them; the results show them per
participant. A reload stores no pause of the unloading page: its closing socket is the pause."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
from sqlalchemy import select

from server.analysis.data import attention_by_participant, study_by_slug
from server.db.models import AttentionEvent, Episode, Participant
from server.i18n import t
from server.studies.service import create_study
from server.studies.spec import StudySpec
from tests.server.conftest import LiveServer, fast_condition, join_training, start_server
from tests.web.browsing import Flow

SLUG = "attention-web"
IDLE_S = 1.0
"""The server's idle limit in this module: a span without input longer than this is idle."""
HIDDEN_S = 1.5
TIMEOUT = 30.0

SET_HIDDEN = """(hidden) => {
  Object.defineProperty(document, "hidden", { value: hidden, configurable: true });
  Object.defineProperty(document, "visibilityState",
    { value: hidden ? "hidden" : "visible", configurable: true });
  document.dispatchEvent(new Event("visibilitychange"));
}"""
"""Headless Chromium keeps a page visible whatever tab is in front: the test tells the page."""
ON_TOP = """([testid, x, y]) => {
  const found = document.elementFromPoint(x, y);
  return found !== null && found.closest(`[data-testid="${testid}"]`) !== null;
}"""
REAL_VISIBILITY = """() => {
  delete document.hidden;
  delete document.visibilityState;
}"""
"""Chromium's own visibility again, where SET_HIDDEN told the page."""
CONNECT_HIDDEN = """
Object.defineProperty(document, "hidden", { value: true, configurable: true });
window.paints = 0;
window.addEventListener("coachable-paint", () => { window.paints += 1; });
"""
COUNT_PAINTS = """() => {
  window.paints = 0;
  window.addEventListener("coachable-paint", () => { window.paints += 1; });
}"""


@pytest.fixture(scope="module")
def web_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """This module's server: an idle limit of a second, and a long grace period (a reload the
    tests make is a pause of the episode)."""
    path = tmp_path_factory.mktemp("attention") / "coachable.db"
    running = start_server(path, grace_period=30.0, attention_idle_s=IDLE_S)
    yield running
    running.stop()


def poll(what: str, check: Any) -> Any:
    """``check()`` once it is truthy; fails after TIMEOUT seconds."""
    deadline = time.monotonic() + TIMEOUT
    while not (found := check()):
        assert time.monotonic() < deadline, f"no {what} within {TIMEOUT} s"
        time.sleep(0.2)
    return found


def events(db: Any) -> list[AttentionEvent]:
    def load(session: Any) -> list[AttentionEvent]:
        rows = list(session.scalars(select(AttentionEvent).order_by(AttentionEvent.id)))
        session.expunge_all()
        return rows

    return db.call(load)


def stored(db: Any, *kinds: str) -> list[AttentionEvent]:
    """The stored events of ``kinds`` once there is one of each, in order of arrival."""
    return poll(
        f"{' and '.join(kinds)} events",
        lambda: (
            (found := [e for e in events(db) if e.kind in kinds])
            and {e.kind for e in found} >= set(kinds)
            and found
        ),
    )


def running_episode(db: Any) -> Episode | None:
    def load(session: Any) -> Episode | None:
        found = session.scalar(select(Episode).where(Episode.t_started.is_not(None)))
        if found is not None:
            session.expunge(found)
        return found

    return db.call(load)


def episode(db: Any, episode_id: int) -> Episode:
    def load(session: Any) -> Episode:
        found = session.get(Episode, episode_id)
        session.expunge(found)
        return found

    return db.call(load)


def test_every_attention_signal_of_the_page_is_stored_and_hiding_it_pauses_the_episode(
    web_server: Any,
    browser: Any,
) -> None:
    db = web_server.db
    # One long episode (200 steps of 250 ms, longer while paused): every span lies within it.
    spec = StudySpec(
        slug=SLUG,
        name="Attention",
        condition_order="fixed",
        fullscreen=True,
        pause_when_hidden=True,
        conditions=[fast_condition(step_wait_ms=250, episodes_per_run=1, countdown_s=0.1)],
        evaluation={"episodes": 0},
    )
    db.call(create_study, spec)
    token = join_training(web_server.url, SLUG)
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    context.add_cookies(
        [{"name": f"coachable-{SLUG}", "value": token, "domain": "127.0.0.1", "path": f"/s/{SLUG}"}]
    )
    page = context.new_page()
    page.set_default_timeout(TIMEOUT * 1000)
    flow = Flow(page, "en", prefix="attention")
    page.goto(f"{web_server.url}/s/{SLUG}")
    # Playwright makes every page believe it has the focus; the real focus, here, moves (set
    # on the page's own renderer, after the navigation).
    context.new_cdp_session(page).send("Emulation.setFocusEmulationEnabled", {"enabled": False})

    # The study asks for fullscreen: a notice over the training says so, with its two buttons.
    ask = page.get_by_test_id("fullscreen-ask")
    ask.wait_for()
    assert t("en", "training.attention.fullscreen") in ask.inner_text()
    go = ask.get_by_role("button", name=t("en", "training.attention.fullscreen_button"))
    skip_label = t("en", "training.attention.fullscreen_skip")
    skip = ask.get_by_role("button", name=skip_label)
    assert go.is_visible() and skip.is_visible()
    flow.shot("fullscreen-ask")
    # The dialog holds the training: no countdown runs and no episode starts behind it (the
    # countdown is 0.1 s; the page has not even connected).
    time.sleep(1.0)
    assert running_episode(db) is None, "an episode started behind the fullscreen dialog"
    assert page.get_by_test_id("hud-run").inner_text() == ""
    # A dialog over the training in the middle of the window: what is under it keeps its place.
    box = ask.bounding_box()
    middle = (box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    assert abs(middle[0] - 640) < 2 and abs(middle[1] - 360) < 2, box
    assert page.evaluate(ON_TOP, ["fullscreen-ask", *middle])
    canvas_under = page.locator("#canvas").bounding_box()
    go.click()
    ask.wait_for(state="detached")
    assert page.locator("#canvas").bounding_box() == canvas_under
    assert page.evaluate("() => document.fullscreenElement === document.documentElement")
    page.evaluate("() => document.exitFullscreen()")  # as the Escape key does
    enter, leave = stored(db, "fullscreen_enter", "fullscreen_exit")[:2]
    assert (enter.kind, leave.kind) == ("fullscreen_enter", "fullscreen_exit")
    assert enter.t_browser < leave.t_browser and enter.t_received <= leave.t_received

    running = poll("running episode", lambda: running_episode(db))
    page.evaluate(COUNT_PAINTS)
    poll("paints", lambda: page.evaluate("() => window.paints") > 3)

    # Another tab takes the focus, then the training's tab has it again.
    other = context.new_page()
    other.bring_to_front()
    blur = stored(db, "blur")[0]
    page.bring_to_front()
    focus = stored(db, "focus")[-1]
    other.close()
    assert blur.t_browser < focus.t_browser
    assert blur.episode_id == focus.episode_id == running.id

    # No input for longer than the idle limit: an idle span, from the last input to the next.
    idle_start = stored(db, "idle_start")[-1]
    page.mouse.move(200, 200)
    page.mouse.move(220, 210)
    idle_end = poll(
        "the end of the idle span",
        lambda: next((e for e in events(db) if e.kind == "idle_end" and e.id > idle_start.id), 0),
    )
    assert idle_end.t_browser - idle_start.t_browser >= IDLE_S
    assert idle_start.episode_id == idle_end.episode_id == running.id

    # Hidden, the page says so and the episode waits: no frame comes until it is shown again.
    page.evaluate(SET_HIDDEN, True)
    time.sleep(0.3)  # what was on its way arrives
    painted = page.evaluate("() => window.paints")
    time.sleep(HIDDEN_S)
    assert page.evaluate("() => window.paints") == painted, "frames came while hidden"
    page.evaluate(SET_HIDDEN, False)
    poll("frames after the pause", lambda: page.evaluate("() => window.paints") > painted + 3)
    hidden, visible, pause, resume = (
        next(e for e in stored(db, "hidden", "visible", "pause", "resume") if e.kind == kind)
        for kind in ("hidden", "visible", "pause", "resume")
    )
    assert visible.t_browser - hidden.t_browser >= HIDDEN_S + 0.3 - 0.01  # the page's own times
    assert hidden.t_received <= visible.t_received
    # The pause: when the server heard the page was hidden, until it heard it was shown.
    assert pause.t_server == pause.t_received and pause.clock_offset is None
    assert resume.t_server - pause.t_server >= HIDDEN_S + 0.3 - 0.05
    assert {e.episode_id for e in (hidden, visible, pause, resume)} == {running.id}

    row = episode(db, running.id)
    assert row.hidden_s == pytest.approx(visible.t_server - hidden.t_server, abs=1e-6)
    assert row.paused_s == pytest.approx(resume.t_server - pause.t_server, abs=1e-6)
    assert row.idle_s >= idle_end.t_server - idle_start.t_server - 1e-6
    assert row.pauses == 0  # no disconnect: the page kept its socket
    everything = events(db)
    assert row.attention_events == len([e for e in everything if e.episode_id == row.id])

    def figures(session: Any) -> list[dict[str, Any]]:
        return attention_by_participant(session, study_by_slug(session, SLUG))

    (shown,) = db.call(figures)
    code = db.call(lambda s: s.scalar(select(Participant.code).where(Participant.pilot.is_(False))))
    assert shown["participant"] == code
    assert shown["hidden_s"] == pytest.approx(row.hidden_s, abs=1e-6)
    assert shown["paused_s"] == pytest.approx(row.paused_s, abs=1e-6)
    assert shown["events"] == sum(e.episode_id is not None for e in everything)

    # A page that comes back hidden (a reload in a background tab) says so at once: the episode
    # waits for it to be shown. The page that unloads says nothing of being hidden (Chromium
    # fires visibilitychange after pagehide): its socket closing is the pause.
    page.evaluate(REAL_VISIBILITY)  # the unloading page is hidden as Chromium says
    page.add_init_script(CONNECT_HIDDEN)
    page.reload()
    # Not fullscreen any more: the dialog asks again and holds the training until answered.
    page.get_by_test_id("fullscreen-ask").get_by_role("button", name=skip_label).click()
    page.get_by_test_id("hud-run").filter(has_text="Run 1").wait_for()
    time.sleep(HIDDEN_S)
    assert page.evaluate("() => window.paints") == 0, "frames came to a hidden page"
    page.evaluate(SET_HIDDEN, False)
    poll("frames once shown", lambda: page.evaluate("() => window.paints") > 3)

    def came_back(found: list[AttentionEvent]) -> bool:
        """The pause of the page that came back hidden is stored, to its end."""
        return [e.kind for e in found[-2:]] == ["pause", "resume"] and (
            found[-1].t_server - found[-2].t_server >= HIDDEN_S - 0.05
        )

    pauses = poll(
        "the pause of the page that came back",
        lambda: (
            (found := [e for e in events(db) if e.kind in ("pause", "resume")])
            and came_back(found)
            and found
        ),
    )
    # One pause before the reload and one of the page that came back hidden: none of the reload.
    assert [e.kind for e in pauses] == ["pause", "resume"] * 2
    shown_or_not = [e.kind for e in events(db) if e.kind in ("hidden", "visible")]
    assert shown_or_not == ["hidden", "visible", "visible"]
    assert episode(db, running.id).outcome is None  # the same episode, still running
    context.close()
