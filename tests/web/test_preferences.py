"""A participant answers preference queries in real Chromium, by key and by button, in English
and German: the live server (uvicorn on loopback) trains a preference condition on Mountain Car,
the page plays both clips from the frames it holds, and the answers are stored and acknowledged.
"""

from __future__ import annotations

from typing import Any

import httpx
import pytest
from sqlalchemy import select

from server.db.models import Participant, PreferenceQuery, TrainingRun
from server.i18n import t
from server.participants.service import token_hash
from tests.server.conftest import DEMOGRAPHICS, add_study, fast_condition
from tests.web.browsing import Flow, new_tab


def join(base_url: str, slug: str, lang: str) -> str:
    """A participant of ``slug`` in ``lang``, moved on to the training page; their token."""
    with httpx.Client(base_url=base_url, timeout=30) as client:
        r = client.post(f"/api/studies/{slug}/participants", json={"language": lang})
        token = r.raise_for_status().json()["token"]
        headers = {"Authorization": f"Bearer {token}"}
        for page, answers in ((0, {"consent": True}), (1, DEMOGRAPHICS), (2, {})):
            client.post(
                f"/api/participant/pages/{page}", json={"answers": answers}, headers=headers
            ).raise_for_status()
    return token


@pytest.mark.parametrize("lang", ["en", "de"])
def test_a_participant_answers_preference_queries_by_key_and_button(
    web_server: Any, browser: Any, lang: str
) -> None:
    slug = f"web-preferences-{lang}"
    condition = fast_condition(
        name="Preferences",
        algorithm="preference",
        interaction="preference",
        hyperparameters={},
        episodes_per_run=4,
        step_wait_ms=10,
        preferences={"every": 1, "queries": 2, "clip_steps": 10, "selection": "random"},
    )
    add_study(web_server.db, slug, condition)
    token = join(web_server.url, slug, lang)
    page = new_tab(browser, lang)
    page.context.add_cookies(
        [{"name": f"coachable-{slug}", "value": token, "url": f"{web_server.url}/s/{slug}"}]
    )
    page.goto(f"{web_server.url}/s/{slug}")
    flow = Flow(page, lang, prefix=f"preferences-{lang}")
    panel = page.locator("#preference")
    panel.get_by_text(t(lang, "training.query_title")).wait_for()
    # The clips loop: the panel moves on through their frames while the episode goes on.
    first = int(panel.get_attribute("data-frame"))
    page.wait_for_timeout(300)
    assert int(panel.get_attribute("data-frame")) > first
    flow.shot("query")
    note = page.locator("#preference-note")
    page.keyboard.press("ArrowLeft")
    note.filter(has_text=t(lang, "training.query_sent")).wait_for()
    # A reload loses the frames the page held: the open queries come again and the page has
    # their frames sent again. The next query is answered by its button.
    sent: list[str] = []
    page.on("websocket", lambda ws: ws.on("framesent", lambda data: sent.append(str(data))))
    page.reload()
    panel.get_by_text(t(lang, "training.query_title")).wait_for()
    assert any('"type":"frames"' in data for data in sent), sent[:3]
    page.get_by_test_id("answer-equal").filter(has_text=t(lang, "training.query_equal")).click()
    note.filter(has_text=t(lang, "training.query_sent")).wait_for()

    with web_server.db.sessions() as session:
        pid = session.scalar(
            select(Participant.id).where(Participant.token_hash == token_hash(token))
        )
        run = session.scalar(select(TrainingRun.id).where(TrainingRun.participant_id == pid))
        rows = list(
            session.scalars(
                select(PreferenceQuery)
                .where(PreferenceQuery.run_id == run, PreferenceQuery.answer.is_not(None))
                .order_by(PreferenceQuery.t_server)
            )
        )
    assert [r.answer for r in rows] == ["left", "equal"]
    for row in rows:
        assert row.t_browser is not None and 0 < row.response_s < 60
        assert len(row.left_frames) >= 10 and len(row.right_frames) >= 10
    page.context.close()
