"""The participant cap: who may still join a study, over the API, the study link and in a race."""

from __future__ import annotations

import asyncio
import html
import threading
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select

from server.db.models import Participant, Study
from server.i18n import t
from server.participants import service
from server.participants.service import PageError, create_participant
from server.studies.service import get_study
from tests.participants.conftest import add_study


def api_join(browser: Any, slug: str) -> httpx.Response:
    return browser.post(f"/api/studies/{slug}/participants", json={"language": "en"})


def api_consent(browser: Any, joined: httpx.Response) -> httpx.Response:
    headers = {"Authorization": f"Bearer {joined.json()['token']}"}
    return browser.post(
        "/api/participant/pages/0", json={"answers": {"consent": True}}, headers=headers
    )


def count(app: Any, slug: str) -> int:
    """Participants of ``slug`` who have consented: those the cap counts."""

    def load(session: Any) -> int:
        study = session.scalar(select(Study).where(Study.slug == slug))
        return service.participant_count(session, study)

    return app.state.db.call(load)


def joined(app: Any, slug: str) -> int:
    def load(session: Any) -> int:
        study = session.scalar(select(Study).where(Study.slug == slug))
        return session.scalar(
            select(func.count(Participant.id)).where(Participant.study_id == study.id)
        )

    return app.state.db.call(load)


def consented_participant(session: Any, slug: str) -> None:
    participant, _ = create_participant(session, get_study(session, slug), "en")
    service.give_consent(session, participant, 0)


def test_the_cap_counts_participants_once_they_consent_then_the_api_answers_409(
    app, browsers
) -> None:
    add_study(app, "capped", participant_cap=2)
    browser = browsers()
    # Joining takes no place: three may join a study of two places ...
    first, second, third = (api_join(browser, "capped") for _ in range(3))
    assert [r.status_code for r in (first, second, third)] == [201, 201, 201]
    assert count(app, "capped") == 0
    # ... and the first two to consent take them; the third is told the study is full.
    assert api_consent(browser, first).status_code == 200
    assert api_consent(browser, second).status_code == 200
    refused = api_consent(browser, third)
    assert refused.status_code == 409 and refused.json()["detail"]["code"] == "study_full"
    late = api_join(browser, "capped")
    assert late.status_code == 409 and late.json()["detail"]["code"] == "study_full"
    assert count(app, "capped") == 2 and joined(app, "capped") == 3


def test_new_visitors_of_a_full_study_are_told_in_their_language_and_joined_ones_resume(
    app, browsers
) -> None:
    add_study(app, "last-place", participant_cap=1)
    first = browsers("de")
    assert first.get("/s/last-place").status_code == 200  # the language choice
    late = browsers("de-AT,de;q=0.8,en;q=0.5")
    assert late.get("/s/last-place").status_code == 200  # not full yet
    first.post("/s/last-place/join", data={"language": "de"})
    assert late.get("/s/last-place").status_code == 200, "a join alone takes no place"
    first.post("/s/last-place/pages/0", data={"consent": "yes"})

    full = late.get("/s/last-place")
    assert full.status_code == 409
    assert t("de", "unavailable.study_full") in html.unescape(full.text)
    assert t("de", "errors.study_full") in html.unescape(full.text)
    # The language page was open before the last place went: choosing now shows the same.
    chosen = late.post("/s/last-place/join", data={"language": "en"})
    assert chosen.status_code == 409 and t("de", "unavailable.study_full") in chosen.text
    english = browsers("en-GB").get("/s/last-place")
    assert t("en", "unavailable.study_full") in english.text

    resumed = first.get("/s/last-place")
    assert resumed.status_code == 200
    assert t("de", "code.title") in html.unescape(resumed.text)
    assert count(app, "last-place") == 1


def test_two_consents_for_the_last_place_one_wins(app, browsers) -> None:
    add_study(app, "race", participant_cap=3)
    for _ in range(2):
        app.state.db.call(consented_participant, "race")
    api_browser, page_browser = browsers(), browsers()
    token = api_join(api_browser, "race").json()["token"]
    page_browser.post("/s/race/join", data={"language": "de"})

    async def both() -> list[httpx.Response]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://study.test") as c:
            c.cookies = page_browser.client.cookies
            return await asyncio.gather(
                c.post(
                    "/api/participant/pages/0",
                    json={"answers": {"consent": True}},
                    headers={"Authorization": f"Bearer {token}"},
                ),
                c.post("/s/race/pages/0", data={"consent": "yes"}),
            )

    api, page = asyncio.run(both())
    # The API says 200 when it wins, the study link sends the winner on with 303.
    assert sorted([api.status_code == 200, page.status_code == 303]) == [False, True]
    if api.status_code == 200:
        assert page.status_code == 409 and t("de", "unavailable.study_full") in page.text
    else:
        assert api.status_code == 409 and api.json()["detail"]["code"] == "study_full"
    assert count(app, "race") == 3


def test_while_one_consent_counts_the_last_place_the_other_waits_for_its_commit(
    app, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two transactions on two connections: the second counts only after the first is stored."""
    add_study(app, "race-db", participant_cap=1)
    ids = [
        app.state.db.call(lambda s: create_participant(s, get_study(s, "race-db"), "en")[0].id)
        for _ in range(2)
    ]
    real_count = service.participant_count
    counted: list[str] = []
    first_counted = threading.Event()
    second_counted = threading.Event()

    def watched_count(session: Any, study: Any) -> int:
        n = real_count(session, study)
        name = threading.current_thread().name
        counted.append(name)
        if name == "first":
            first_counted.set()
            # Without the study's lock the second consent would count now, beside this one.
            second_counted.wait(timeout=2.0)
        else:
            second_counted.set()
        return n

    monkeypatch.setattr(service, "participant_count", watched_count)
    outcomes: dict[str, str] = {}

    def consent(name: str, participant_id: int) -> None:
        try:
            app.state.db.call(
                lambda s: service.give_consent(s, s.get(Participant, participant_id), 0)
            )
            outcomes[name] = "consented"
        except PageError as err:
            outcomes[name] = err.code

    first = threading.Thread(target=consent, args=("first", ids[0]), name="first")
    first.start()
    assert first_counted.wait(timeout=30)  # the first consent holds the study now
    second = threading.Thread(target=consent, args=("second", ids[1]), name="second")
    second.start()
    first.join(60)
    second.join(60)
    assert outcomes == {"first": "consented", "second": "study_full"}
    assert counted == ["first", "second"]
    assert count(app, "race-db") == 1
