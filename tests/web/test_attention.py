"""The training page's attention events in real Chromium: hiding the page stores a hidden and a
visible event, with browser and server times, credited to the running episode, whose hidden
seconds are the span between them; the results show them per participant."""

from __future__ import annotations

import time
from typing import Any

import pytest
from sqlalchemy import select

from server.analysis.data import attention_by_participant, study_by_slug
from server.db.models import AttentionEvent, Episode, Participant
from tests.server.conftest import add_study, fast_condition, join_training

SLUG = "attention-web"
HIDDEN_S = 1.5
TIMEOUT = 30.0

SET_HIDDEN = """(hidden) => {
  Object.defineProperty(document, "hidden", { value: hidden, configurable: true });
  Object.defineProperty(document, "visibilityState",
    { value: hidden ? "hidden" : "visible", configurable: true });
  document.dispatchEvent(new Event("visibilitychange"));
}"""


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


def running_episode(db: Any) -> Episode | None:
    def load(session: Any) -> Episode | None:
        found = session.scalar(select(Episode).where(Episode.t_started.is_not(None)))
        if found is not None:
            session.expunge(found)
        return found

    return db.call(load)


def test_hiding_the_page_stores_the_events_and_the_episodes_hidden_seconds(
    web_server: Any,
    browser: Any,
) -> None:
    db = web_server.db
    # One long episode (200 steps of 60 ms): the hidden span lies within it.
    condition = fast_condition(step_wait_ms=60, episodes_per_run=1, countdown_s=0.1)
    add_study(db, SLUG, condition)
    token = join_training(web_server.url, SLUG)
    context = browser.new_context()
    context.add_cookies(
        [{"name": f"coachable-{SLUG}", "value": token, "domain": "127.0.0.1", "path": f"/s/{SLUG}"}]
    )
    page = context.new_page()
    page.goto(f"{web_server.url}/s/{SLUG}")
    poll("running episode", lambda: running_episode(db))
    time.sleep(0.5)

    page.evaluate(SET_HIDDEN, True)
    time.sleep(HIDDEN_S)
    page.evaluate(SET_HIDDEN, False)
    stored = poll("hidden and visible events", lambda: len(events(db)) >= 2 and events(db))
    hidden = next(e for e in stored if e.kind == "hidden")
    visible = next(e for e in stored if e.kind == "visible")
    assert hidden.t_browser < visible.t_browser
    assert visible.t_browser - hidden.t_browser >= HIDDEN_S - 0.01  # the page's own times
    assert hidden.t_received <= visible.t_received
    assert hidden.episode_id == visible.episode_id is not None

    def episode(session: Any) -> Episode:
        found = session.get(Episode, hidden.episode_id)
        session.expunge(found)
        return found

    row = db.call(episode)
    assert row.hidden_s == pytest.approx(visible.t_server - hidden.t_server, abs=1e-6)
    assert row.hidden_s >= HIDDEN_S - 0.2
    assert row.attention_events == len([e for e in stored if e.episode_id == row.id])

    def figures(session: Any) -> list[dict[str, Any]]:
        return attention_by_participant(session, study_by_slug(session, SLUG))

    (shown,) = db.call(figures)
    code = db.call(lambda s: s.scalar(select(Participant.code).where(Participant.pilot.is_(False))))
    assert shown["participant"] == code and shown["hidden_s"] == pytest.approx(
        row.hidden_s, abs=1e-6
    )
    context.close()
