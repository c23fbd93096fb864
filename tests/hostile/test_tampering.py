"""Tampering: another participant's token or frames, another study's link or condition, a hello
naming what it may not, replayed and out-of-order events, events of an episode that ended.

Against uvicorn on loopback: participants A and B train the same Mountain Car condition of study
``x``; study ``y`` has a taxi condition and a participant of its own.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select

from server.db.models import Participant, QuestionnaireResponse, TrainingRun
from server.live.sim_client import OracleBehaviour
from server.participants.service import token_hash
from tests.hostile.conftest import BackgroundPage, RawPage
from tests.server.conftest import LiveServer, add_study, fast_condition, join_training, start_server
from tests.server.test_live import run_rows


@dataclass
class Study:
    """The server and the participants' tokens."""

    server: LiveServer
    a: str
    b: str
    y: str
    """The participant of study ``y``."""
    b_page: BackgroundPage


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Study]:
    """Study ``x`` with A and B on their training page (B training, advising now and then),
    study ``y`` with its own participant."""
    server = start_server(tmp_path_factory.mktemp("tamper") / "coachable.db")
    add_study(server.db, "x", fast_condition(step_wait_ms=50, episodes_per_run=20))
    taxi = fast_condition(
        name="Taxi", env="taxi", algorithm="supervised_advice", hyperparameters={}
    )
    add_study(server.db, "y", taxi)
    a, b, y = (join_training(server.url, slug) for slug in ("x", "x", "y"))
    behaviour = OracleBehaviour("mountain_car", ("advice",), 0.2, seed=5)
    b_page = BackgroundPage(server.ws_url, b, behaviour=behaviour, seed=5)
    b_page.run(b_page.page.open())
    b_page.run(b_page.page.wait_type("ack", timeout=60))
    yield Study(server, a, b, y, b_page)
    b_page.stop()
    server.stop()


@pytest.fixture
def page_a(study: Study) -> Iterator[RawPage]:
    """A's page, connected and on screen."""
    page = RawPage(study.server.ws_url, study.a)
    welcome = page.open()
    assert welcome["env"] == "mountain_car"
    page.wait(lambda m: m["type"] == "frame")
    yield page
    page.close()


def participant(server: LiveServer, token: str) -> Participant:
    """The participant with ``token``, as stored."""
    with server.db.sessions() as session:
        found = session.scalar(
            select(Participant).where(Participant.token_hash == token_hash(token))
        )
        session.expunge_all()
    return found


def count(server: LiveServer, model: Any, participant_id: int) -> int:
    """Rows of ``model`` (questionnaire answers or runs) of one participant."""
    with server.db.sessions() as session:
        return session.scalar(
            select(func.count(model.id)).where(model.participant_id == participant_id)
        )


def hello_answer(study: Study, hello: dict[str, Any]) -> Any:
    """The server's answer to ``hello`` on a fresh socket, and how it then closed."""
    page = RawPage(study.server.ws_url, study.a)
    page.connect()
    answer = page.send(json.dumps(hello), lambda m: m["type"] in ("welcome", "error"))
    closed = page.wait(lambda m: False) if answer.error else None
    page.close()
    return answer, closed


def test_a_token_reaches_only_its_own_participant_over_http(study):
    url = study.server.url
    a, b = participant(study.server, study.a), participant(study.server, study.b)
    b_answers = count(study.server, QuestionnaireResponse, b.id)
    with httpx.Client(base_url=url) as client:
        me = client.get("/api/participant", headers={"Authorization": f"Bearer {study.a}"})
        assert me.status_code == 200 and me.json()["code"] == a.code != b.code
        # A submits the page B is on: it is A's own training page, which no form ends.
        r = client.post(
            f"/api/participant/pages/{b.progress}",
            json={"answers": {"age": "30-39"}},
            headers={"Authorization": f"Bearer {study.a}"},
        )
        assert r.status_code == 409 and r.json()["detail"]["code"] == "not_a_form"
        # B's anonymous code, or B's token altered by one character, is no token.
        forged = study.b[:-1] + ("A" if study.b[-1] != "A" else "B")
        for token in (b.code, forged):
            r = client.get("/api/participant", headers={"Authorization": f"Bearer {token}"})
            assert r.status_code == 401
    after = participant(study.server, study.b)
    assert after.progress == b.progress
    assert count(study.server, QuestionnaireResponse, b.id) == b_answers


def test_a_page_can_name_only_its_own_frames_and_nothing_of_b_changes(study, page_a):
    _, _, _, b_before = run_rows(study.server.db, study.b)
    # B trains at A's pace and started first: its frame numbers are ahead of A's.
    a_seq = page_a.last_frame["seq"]
    b_page = study.b_page.page
    b_latest = study.b_page.run(b_page.wait_paint(lambda p: p.seq >= a_seq, timeout=60)).seq
    # B's session numbers its frames on its own: a frame A was never sent is unknown to A's.
    ahead = max(b_latest, page_a.last_frame["seq"]) + 1000
    refused = page_a.event("advice", id="a-on-b", action=2, frame=ahead)
    assert refused.error["code"] == "unknown_frame" and refused.error["ref"] == "a-on-b"
    # A frame number both sessions sent names A's own frame, and A's event goes to A's run.
    taken = page_a.event("advice", id="a-own", action=2, frame=a_seq)
    assert taken.message["type"] == "ack" and a_seq <= b_latest
    # B's token altered by one character opens no session.
    forged = study.b[:-1] + ("A" if study.b[-1] != "A" else "B")
    answer, closed = hello_answer(study, {"type": "hello", "token": forged})
    assert answer.error["code"] == "unknown_token" and closed.close_code == 1008
    runs_a, _, _, a_events = run_rows(study.server.db, study.a)
    runs_b, _, _, b_after = run_rows(study.server.db, study.b)
    assert {e.client_id for e in a_events} >= {"a-own"} and "a-on-b" not in {
        e.client_id for e in a_events
    }
    assert {e.run_id for e in a_events} <= {r.id for r in runs_a}
    # B's events: the ones before are unchanged, none of A's among them; B trained on.
    before = {(e.id, e.client_id, e.accepted, e.step) for e in b_before}
    assert before <= {(e.id, e.client_id, e.accepted, e.step) for e in b_after}
    assert not {"a-on-b", "a-own"} & {e.client_id for e in b_after}
    assert {e.run_id for e in b_after} <= {r.id for r in runs_b}


def test_a_token_of_one_study_opens_nothing_of_another(study):
    x = participant(study.server, study.a)
    x_answers = count(study.server, QuestionnaireResponse, x.id)
    cookie = {"Cookie": f"coachable-y={study.a}"}
    with httpx.Client(base_url=study.server.url) as client:
        # Study y's link with x's token: a new visitor's language choice, not x's page.
        page = client.get("/s/y", headers=cookie)
        assert page.status_code == 200
        assert x.code not in page.text and 'action="/s/y/join"' in page.text
        # Submitting y's first page with it changes nothing: back to the link.
        posted = client.post(
            "/s/y/pages/0", headers=cookie, content="consent=yes", follow_redirects=False
        )
        assert posted.status_code == 303 and posted.headers["location"] == "/s/y"
    assert participant(study.server, study.a).progress == x.progress
    assert count(study.server, QuestionnaireResponse, x.id) == x_answers
    # Over the live socket the token trains its own condition, whatever the hello names.
    for extra in ({"study": "y"}, {"condition": 1}, {"condition_id": 2}):
        answer, closed = hello_answer(study, {"type": "hello", "token": study.a, **extra})
        assert answer.error["code"] == "bad_message"
        assert (closed.close_code, closed.close_reason) == (1008, "bad_message")
    answer, _ = hello_answer(study, {"type": "hello", "token": study.a})
    assert answer.message["type"] == "welcome" and answer.message["env"] == "mountain_car"


def test_a_hello_naming_a_run_is_refused_and_a_resume_goes_by_the_servers_state(study, page_a):
    a = participant(study.server, study.a)
    runs = count(study.server, TrainingRun, a.id)
    for extra in ({"run": 1}, {"run_id": 1}, {"episode": 2}, {"seq": 5}):
        hello = {"type": "hello", "token": study.a, "resume": True, **extra}
        answer, closed = hello_answer(study, hello)
        assert answer.error["code"] == "bad_message", extra
        assert closed.close_code == 1008
    # A resume naming a frame never sent is taken for the record: the server goes on from its
    # own state, numbering frames on from the last it sent.
    last = page_a.last_frame["seq"]
    page_a.close()
    hello = {"type": "hello", "token": study.a, "resume": True, "last_seq": 10**9}
    page_a.connect()
    welcome = page_a.send(json.dumps(hello), lambda m: m["type"] in ("welcome", "error"))
    assert welcome.message["type"] == "welcome" and welcome.message["resumed"] is True
    frame = page_a.wait(lambda m: m["type"] == "frame").message
    assert last < frame["seq"] < 10**9
    assert count(study.server, TrainingRun, a.id) == runs


def test_a_replayed_event_is_stored_once_and_answered_as_a_duplicate(study, page_a):
    first = page_a.event("advice", id="replayed", action=2)
    assert first.message["type"] == "ack"
    again = page_a.event("advice", id="replayed", action=0)
    assert again.error["code"] == "duplicate" and again.error["ref"] == "replayed"
    # After a reconnect too (a page resending what it is not sure was taken).
    page_a.close()
    page_a.open()
    resent = page_a.event("advice", id="replayed", action=2)
    assert resent.error["code"] == "duplicate"
    _, _, _, events = run_rows(study.server.db, study.a)
    stored = [(e.client_id, e.action, e.accepted) for e in events if e.client_id == "replayed"]
    assert stored == [("replayed", 2, True)]


def test_out_of_order_events_are_taken_by_their_own_times_within_what_is_possible(study, page_a):
    # Early in an episode, so that the episode outlasts the test.
    frame = page_a.wait(lambda m: m["type"] == "frame" and m["step"] <= 3).message
    sent, seq = frame["t"], frame["seq"]  # server ms; A's clock is the server's (one machine)
    # Browser times going backwards: each event is taken with its own time.
    later = page_a.event("advice", id="later", action=2, frame=seq, t=sent + 400.0)
    earlier = page_a.event("advice", id="earlier", action=2, frame=seq, t=sent + 100.0)
    assert later.message["type"] == earlier.message["type"] == "ack"
    # Times that cannot be: pressed after arriving, or before the frame it names was sent.
    t_future = time.time() * 1000.0 + 5000.0
    future = page_a.event("advice", id="future", action=2, frame=seq, t=t_future)
    past = page_a.event("advice", id="past", action=2, frame=seq, t=sent - 5000.0)
    assert future.error["code"] == past.error["code"] == "bad_time"
    assert "after it arrived" in future.error["message"]
    assert "before its frame was sent" in past.error["message"]
    # A frame not sent yet; a paint of a frame never sent, or painted in the future.
    ahead = page_a.event("advice", id="ahead", action=1, frame=seq + 500)
    assert ahead.error["code"] == "unknown_frame"
    never = json.dumps({"type": "shown", "seq": seq + 500, "t": sent})
    assert page_a.send(never).error["code"] == "unknown_frame"
    latest = page_a.last_frame["seq"]
    painted = json.dumps({"type": "shown", "seq": latest, "t": time.time() * 1000.0 + 60_000})
    assert page_a.send(painted).error["code"] == "bad_time"
    _, _, _, events = run_rows(study.server.db, study.a)
    mine = [e for e in events if e.client_id in ("later", "earlier", "future", "past", "ahead")]
    assert [(e.client_id, e.accepted) for e in mine] == [("later", True), ("earlier", True)]
    assert (mine[0].t_browser, mine[1].t_browser) == pytest.approx(
        ((sent + 400.0) / 1000.0, (sent + 100.0) / 1000.0)
    )
    assert mine[0].t_server > mine[1].t_server  # stored in arrival order, by their own times
    assert mine[0].step == mine[1].step == frame["step"]


def test_events_of_an_ended_episode_are_refused_and_of_a_long_gone_one_not_even_stored(
    study, page_a
):
    first = page_a.last_frame
    episodes = [first["episode"]]
    for _ in range(3):  # three resets: three more episodes
        page_a.post({"type": "reset", "t": time.time() * 1000.0})
        fresh = page_a.wait(lambda m: m["type"] == "frame" and m["episode"] > episodes[-1])
        episodes.append(fresh.message["episode"])
        if len(episodes) == 2:
            # The first episode has ended: an event on its frame is stored as refused.
            over = page_a.event("advice", id="after-the-end", action=2, frame=first["seq"])
            assert over.error["code"] == "not_running"
            assert over.error["message"] == "the episode is over"
    # Three episodes later its frames are long gone: refused, and not stored at all.
    gone = page_a.event("advice", id="long-gone", action=2, frame=first["seq"])
    assert gone.error["code"] == "stale_frame"
    _, by_run, _, events = run_rows(study.server.db, study.a)
    stored = {e.client_id: e for e in events}
    assert "long-gone" not in stored
    ended = stored["after-the-end"]
    assert (ended.accepted, ended.reason) == (False, "the episode is over")
    (episode,) = [e for es in by_run.values() for e in es if e.id == ended.episode_id]
    assert episode.number == first["episode"] and episode.outcome == "reset"
