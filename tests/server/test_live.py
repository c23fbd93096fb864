"""Live sessions end to end: simulated pages over real WebSockets against uvicorn on loopback."""

from __future__ import annotations

import asyncio
import json

import pytest
from sqlalchemy import select
from websockets.asyncio.client import connect

from agents.agent import FusionAgent
from agents.evaluation import evaluate
from envs import make_env
from server.admin.monitor import connection_health, episode_attention
from server.db.models import (
    AttentionEvent,
    Checkpoint,
    Episode,
    Interaction,
    Participant,
    Step,
    TrainingRun,
)
from server.live.sim_client import Network, OracleBehaviour, SimulatedPage
from server.participants.service import token_hash
from server.studies.service import create_study
from server.studies.spec import StudySpec
from tests.server.conftest import add_study, fast_condition, join_training, start_server


def run_rows(db, token):
    """The participant's runs, episodes (by run), steps (by episode) and interactions."""

    def load(session):
        pid = session.scalar(
            select(Participant.id).where(Participant.token_hash == token_hash(token))
        )
        runs = list(
            session.scalars(
                select(TrainingRun)
                .where(TrainingRun.participant_id == pid)
                .order_by(TrainingRun.id)
            )
        )
        episodes = {
            r.id: list(
                session.scalars(
                    select(Episode).where(Episode.run_id == r.id).order_by(Episode.index)
                )
            )
            for r in runs
        }
        steps = {
            e.id: list(
                session.scalars(select(Step).where(Step.episode_id == e.id).order_by(Step.index))
            )
            for es in episodes.values()
            for e in es
        }
        events = list(
            session.scalars(
                select(Interaction)
                .where(Interaction.run_id.in_([r.id for r in runs]))
                .order_by(Interaction.id)
            )
        )
        return runs, episodes, steps, events

    return db.call(load)


def participant_id(db, token: str) -> int:
    """The id of the participant with ``token``."""
    return db.call(
        lambda session: session.scalar(
            select(Participant.id).where(Participant.token_hash == token_hash(token))
        )
    )


def test_oracle_participant_trains_mountain_car_and_the_agent_learns(live_server):
    add_study(live_server.db, "learn", fast_condition(episodes_per_run=5, familiarization=True))
    token = join_training(live_server.url, "learn")

    async def scenario():
        page = SimulatedPage(
            live_server.ws_url,
            token,
            Network(delay=0.005, jitter=0.005),
            OracleBehaviour("mountain_car", ("advice",), 0.3, seed=1),
            seed=1,
        )
        await page.open()
        welcome = await page.wait_type("welcome")
        assert welcome["kinds"] == ["advice"] and welcome["resumed"] is False
        # The familiarization: the participant says they have understood after 20 steps.
        await page.wait_paint(lambda p: p.header["phase"] == "familiarization" and p.step >= 20)
        page.send({"type": "finish", "t": page.browser_time() * 1000})
        await page.wait_type("training_end", timeout=120)
        await page.close()
        return page

    page = asyncio.run(scenario())
    runs, episodes, steps, events = run_rows(live_server.db, token)
    assert [(r.kind, r.status) for r in runs] == [
        ("familiarization", "completed"),
        ("training", "completed"),
    ]
    training = episodes[runs[1].id]
    assert [e.number for e in training] == [1, 2, 3, 4, 5]
    assert all(e.counted for e in training)
    # Later episodes reach the flag, and the learned model alone does too. (One of the last two
    # may fall short: the run's seed is random and the teacher's timing varies; it happened in
    # about one run in two hundred, with the learned model reaching the flag 9 or 10 times of 10.)
    assert training[-1].success or training[-2].success
    with live_server.db.sessions() as session:
        final = session.scalar(
            select(Checkpoint.agent).where(
                Checkpoint.run_id == runs[1].id, Checkpoint.kind == "run"
            )
        )
    learned = evaluate(FusionAgent.load(final), make_env("mountain_car"), episodes=10)
    assert learned.success_rate >= 0.7
    # Every step streamed is stored, contiguous; every frame the page painted is among them.
    stored = set()
    for es in episodes.values():
        for e in es:
            assert [s.index for s in steps[e.id]] == list(range(e.steps))
            stored |= {(e.run_id, e.number, s.index) for s in steps[e.id]}
    run_of = {("familiarization", 1): runs[0].id, ("training", 1): runs[1].id}
    painted = {
        (run_of[(p.header["phase"], p.header["run"])], p.header["episode"], p.step)
        for p in page.paints.values()
    }
    last_steps = {(e.run_id, e.number, e.steps) for es in episodes.values() for e in es}
    assert painted - stored <= last_steps  # a finish leaves the step on screen unexecuted
    # Every event sent is stored, with its browser time and where it was credited.
    assert {p.id for p in page.presses} == {ev.client_id for ev in events}
    acked = {m["id"] for m in page.messages if m["type"] == "ack"}
    assert acked == {ev.client_id for ev in events if ev.accepted}
    by_id = {ev.client_id: ev for ev in events}
    for press in page.presses:
        assert abs(by_id[press.id].t_browser - press.t) < 1e-6
    assert sum(e.advice for es in episodes.values() for e in es) == len(acked)
    participant_frames = sum(e.frames_sent for es in episodes.values() for e in es)
    assert participant_frames == page.frames_received


def test_reload_mid_episode_resumes_with_no_gap_in_steps(live_server):
    # 100 ms steps: the server sees the page go before it executes a step the page never saw.
    add_study(
        live_server.db, "reload", fast_condition(episodes_per_run=1, runs=1, step_wait_ms=100)
    )
    token = join_training(live_server.url, "reload")

    async def scenario():
        first = SimulatedPage(live_server.ws_url, token)
        await first.open()
        before = await first.wait_paint(lambda p: p.step >= 30)
        await first.close()  # the participant reloads the page
        await asyncio.sleep(0.3)
        second = SimulatedPage(live_server.ws_url, token)
        await second.open()
        welcome = await second.wait_type("welcome")
        resumed = await second.wait_paint(lambda p: True)
        await second.wait_paint(lambda p: p.step >= resumed.step + 3)
        second.send({"type": "finish", "t": second.browser_time() * 1000})
        await second.wait_type("training_end", timeout=60)
        await second.close()
        return first, second, welcome, before, resumed

    first, second, welcome, before, resumed = asyncio.run(scenario())
    assert welcome["resumed"] is True
    last_before = max(p.step for p in first.paints.values())
    assert last_before >= before.step
    # The same episode goes on where the first page left it.
    assert resumed.header["episode"] == 1 and resumed.step in (last_before, last_before + 1)
    runs, episodes, steps, _ = run_rows(live_server.db, token)
    (episode,) = episodes[runs[0].id]
    assert episode.pauses == 1 and episode.outcome == "finished"
    assert episode.reanchors >= 1  # the schedule starts again after the pause
    assert episode.lateness_p50 is not None and episode.lateness_max >= episode.lateness_p99
    assert [s.index for s in steps[episode.id]] == list(range(episode.steps))


def test_a_run_resumes_from_its_checkpoint_when_the_grace_period_is_over(live_server):
    add_study(live_server.db, "grace", fast_condition(episodes_per_run=2, runs=1))
    token = join_training(live_server.url, "grace")

    async def scenario():
        first = SimulatedPage(live_server.ws_url, token)
        await first.open()
        await first.wait_paint(lambda p: p.header["episode"] == 2 and p.step >= 5, timeout=60)
        await first.close()
        # The grace period runs out and the session ends (waiting, not timing: a late timer
        # on a busy machine would let the second page back into the same session).
        sessions = live_server.app.state.hub.sessions
        pid = participant_id(live_server.db, token)
        deadline = asyncio.get_running_loop().time() + 60
        while pid in sessions:
            assert asyncio.get_running_loop().time() < deadline, "the session never ended"
            await asyncio.sleep(0.2)
        second = SimulatedPage(live_server.ws_url, token)
        await second.open()
        start = await second.wait_type("run_start")
        await second.wait_type("training_end", timeout=60)
        await second.close()
        return start

    start = asyncio.run(scenario())
    assert start["episodes_done"] == 1  # from the checkpoint after episode 1
    runs, episodes, steps, _ = run_rows(live_server.db, token)
    assert [(e.index, e.number, e.outcome, e.counted) for e in episodes[runs[0].id]][:2] == [
        (0, 1, episodes[runs[0].id][0].outcome, True),
        (1, 2, "interrupted", False),
    ]
    replayed = episodes[runs[0].id][2]
    assert (replayed.index, replayed.number, replayed.counted) == (2, 2, True)
    assert runs[0].status == "completed" and runs[0].episodes_done == 2
    # The interrupted episode's steps were kept as they were streamed.
    interrupted = episodes[runs[0].id][1]
    assert len(steps[interrupted.id]) >= 5


def test_bad_messages_get_a_clear_error_and_change_nothing(live_server):
    add_study(
        live_server.db,
        "bad",
        fast_condition(step_wait_ms=40, episodes_per_run=1, interaction_limit=2, resettable=False),
    )
    token = join_training(live_server.url, "bad")

    async def scenario():
        page = SimulatedPage(live_server.ws_url, token)
        await page.open()
        await page.wait_paint(lambda p: p.step >= 1)
        t = page.browser_time() * 1000
        bad = [
            ('{"type": "wave", "t": 1}', "unknown_type"),
            ("not json", "bad_json"),
            (json.dumps({"type": "advice", "id": "a1", "action": "left", "t": t}), "bad_message"),
            (json.dumps({"type": "advice", "id": "a2", "action": 1, "t": "soon"}), "bad_message"),
            (json.dumps({"type": "feedback", "id": "a3", "value": 1, "t": t}), "wrong_kind"),
            (json.dumps({"type": "advice", "id": "a4", "action": 7, "t": t}), "bad_action"),
            (json.dumps({"type": "reset", "t": t}), "not_allowed"),
            # A study that does not pause for a hidden page: the page has nothing to say.
            (json.dumps({"type": "visibility", "hidden": True, "t": t}), "not_allowed"),
            (json.dumps({"type": "shown", "seq": 10**6, "t": t}), "unknown_frame"),
        ]
        codes = []
        for text, _ in bad:
            start = len(page.messages)
            page.send_raw(text)
            codes.append((await page.wait_type("error", start=start))["code"])
        accepted = [page.press("advice", action=2), page.press("advice", action=2)]
        for press in accepted:
            await page.wait_for(lambda m, p=press: m.get("id") == p.id)
        start = len(page.messages)
        over = page.press("advice", action=0)
        refusal = await page.wait_for(lambda m: m.get("ref") == over.id, start=start)
        start = len(page.messages)
        page.send({"type": "advice", "id": accepted[0].id, "action": 0, "t": t})
        duplicate = await page.wait_type("error", start=start)
        await page.wait_paint(lambda p: p.header["interactions_left"] == 0)  # the HUD shows it
        page.send({"type": "finish", "t": page.browser_time() * 1000})
        await page.wait_type("training_end", timeout=60)
        await page.close()
        return [c for _, c in bad], codes, accepted, refusal, duplicate, page

    expected, codes, accepted, refusal, duplicate, page = asyncio.run(scenario())
    assert codes == expected
    assert refusal["code"] == "interaction_limit" and "limit of 2" in refusal["message"]
    assert duplicate["code"] == "duplicate"
    acks = [m for m in page.messages if m["type"] == "ack"]
    assert [a["interactions_left"] for a in acks] == [1, 0]
    runs, episodes, _, events = run_rows(live_server.db, token)
    (episode,) = episodes[runs[0].id]
    # Only the two accepted events and the refused one are stored; the episode counts them.
    assert [(e.client_id, e.accepted) for e in events] == [
        (accepted[0].id, True),
        (accepted[1].id, True),
        (refusal["ref"], False),
    ]
    assert "limit" in events[2].reason
    assert (episode.advice, episode.refused) == (2, 1)


def test_a_second_page_of_the_same_participant_takes_over(live_server):
    add_study(live_server.db, "twice", fast_condition(episodes_per_run=1))
    token = join_training(live_server.url, "twice")

    async def scenario():
        first = SimulatedPage(live_server.ws_url, token)
        await first.open()
        await first.wait_paint(lambda p: p.step >= 3)
        second = SimulatedPage(live_server.ws_url, token)
        await second.open()
        replaced = await first.wait_type("error")
        await second.wait_paint(lambda p: p.step >= 6)
        second.send({"type": "finish", "t": second.browser_time() * 1000})
        await second.wait_type("training_end", timeout=30)
        await first.close()
        await second.close()
        return replaced, first, second

    replaced, first, second = asyncio.run(scenario())
    assert replaced["code"] == "replaced"
    assert first.closed.is_set()
    assert second.messages[0]["type"] == "welcome" and second.messages[0]["resumed"] is True


def test_a_veto_in_the_taxi_prevents_the_planned_step(live_server):
    add_study(
        live_server.db,
        "veto",
        fast_condition(
            name="Supervised Advice",
            env="taxi",
            algorithm="supervised_advice",
            hyperparameters={},
            # Slow enough that the late veto arrives before step 1 executes, which may end the
            # episode (a taxi starts where its first step cannot, thesis 5.1).
            step_wait_ms=1000,
            episodes_per_run=1,
            interaction_limit=20,
        ),
    )
    token = join_training(live_server.url, "veto")

    async def scenario():
        page = SimulatedPage(live_server.ws_url, token)
        await page.open()
        welcome = await page.wait_type("welcome")
        shown = await page.wait_paint(lambda p: p.step == 0)
        veto = page.press("veto")
        ack = await page.wait_for(lambda m: m.get("id") == veto.id)
        replanned = await page.wait_paint(lambda p: p.step == 0 and p.seq > shown.seq)
        await page.wait_paint(lambda p: p.step == 1)
        page.send(
            {"type": "veto", "id": "late-veto", "t": page.browser_time() * 1000, "frame": shown.seq}
        )
        refusal = await page.wait_for(lambda m: m.get("ref") == "late-veto")
        page.send({"type": "finish", "t": page.browser_time() * 1000})
        await page.wait_type("training_end", timeout=30)
        await page.close()
        return welcome, shown, ack, replanned, refusal

    welcome, shown, ack, replanned, refusal = asyncio.run(scenario())
    assert welcome["kinds"] == ["advice", "veto"] and welcome["interaction_limit"] == 20
    assert shown.header["overlay"]["kind"] == "arrows"
    assert ack["type"] == "ack" and ack["interactions_left"] == 19
    vetoed = shown.header["planned"]
    assert replanned.header["planned"] != vetoed
    assert replanned.header["overlay"]["lit"] == replanned.header["planned"]
    assert refusal["code"] == "stale_step"
    runs, episodes, steps, events = run_rows(live_server.db, token)
    (episode,) = episodes[runs[0].id]
    first = steps[episode.id][0]
    assert (first.planned, first.executed) == (vetoed, replanned.header["planned"])
    assert [(e.kind, e.accepted) for e in events] == [("veto", True), ("veto", False)]
    assert episode.vetoes == 1 and episode.refused == 1


def test_messages_go_uncompressed_unless_the_settings_say_so(live_server, tmp_path):
    async def extensions(url):
        async with connect(url) as ws:  # offers permessage-deflate, as browsers do
            return ws.response.headers.get("Sec-WebSocket-Extensions")

    # Frames are PNGs already: deflating them again would cost the event loop for little.
    assert asyncio.run(extensions(live_server.ws_url)) is None
    compressed = start_server(tmp_path / "coachable.db", ws_compression=True)
    try:
        assert "permessage-deflate" in asyncio.run(extensions(compressed.ws_url))
    finally:
        compressed.stop()


def test_a_hidden_page_pauses_the_episode_beyond_the_grace_period_and_resumes_it(live_server):
    spec = StudySpec(
        slug="hidden",
        name="hidden",
        condition_order="fixed",
        pause_when_hidden=True,
        conditions=[fast_condition(episodes_per_run=1, runs=1, step_wait_ms=40)],
        evaluation={"episodes": 0},
    )
    live_server.db.call(create_study, spec)
    token = join_training(live_server.url, "hidden")
    grace = live_server.app.state.settings.grace_period
    away = grace + 0.5  # longer than a page that went away is waited for

    async def scenario():
        page = SimulatedPage(live_server.ws_url, token)
        await page.open()
        welcome = await page.wait_type("welcome")
        before = await page.wait_paint(lambda p: p.step >= 5)
        page.visibility(True)
        await asyncio.sleep(0.3)  # what was on its way arrives
        frames = page.frames_received
        await asyncio.sleep(away - 0.3)
        frames_while_hidden = page.frames_received - frames
        # The monitor shows the page hidden, its episode waiting.
        session = live_server.app.state.hub.sessions[participant_id(live_server.db, token)]
        health = connection_health(session, asyncio.get_running_loop().time())
        page.visibility(False)
        after = await page.wait_paint(lambda p: p.step > before.step + 3)
        page.send({"type": "finish", "t": page.browser_time() * 1000})
        await page.wait_type("training_end", timeout=60)
        await page.close()
        return welcome, before, after, frames_while_hidden, health

    welcome, before, after, frames_while_hidden, health = asyncio.run(scenario())
    assert welcome["pause_when_hidden"] is True
    assert health["state"] == "hidden" and health["grace_left"] is None
    assert frames_while_hidden == 0  # the steps waited
    runs, episodes, steps, _ = run_rows(live_server.db, token)
    # The same episode went on: not interrupted, no disconnect, its steps without a gap.
    (episode,) = episodes[runs[0].id]
    assert episode.outcome == "finished" and episode.pauses == 0
    assert after.header["episode"] == before.header["episode"] == 1
    assert [s.index for s in steps[episode.id]] == list(range(episode.steps))
    pid = participant_id(live_server.db, token)
    stored = live_server.db.call(
        lambda s: [
            (e.kind, e.episode_id, e.t_server)
            for e in s.scalars(
                select(AttentionEvent)
                .where(AttentionEvent.participant_id == pid)
                .order_by(AttentionEvent.id)
            )
        ]
    )
    assert [(kind, ep) for kind, ep, _ in stored] == [("pause", episode.id), ("resume", episode.id)]
    paused = stored[1][2] - stored[0][2]
    assert paused >= away - 0.05
    assert episode.paused_s == pytest.approx(paused, abs=1e-6)
    figures = live_server.db.call(episode_attention, [episode.id])[episode.id]
    assert figures["paused_s"] == episode.paused_s and figures["events"] == 2
    # No step was sent while the episode was paused.
    sent = [s.t_sent for s in steps[episode.id]]
    assert not [t for t in sent if stored[0][2] + 0.1 < t < stored[1][2]]
