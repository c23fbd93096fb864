"""The network drops, or the page reloads, in the middle of an episode: the run goes on with no
gap, and every event the page sent is stored once.

tests/server/test_live.py already has a reload's steps (the same episode goes on, no gap in its
steps); what is added here is a connection cut without a close frame, and the events in flight
when the page goes away.
"""

from __future__ import annotations

import asyncio
from collections import Counter

from server.live.sim_client import Network, SimulatedPage
from tests.faults.conftest import (
    acked,
    answer,
    assert_steps_have_no_gap,
    cut_network,
    new_participant,
    resend,
)
from tests.server.conftest import start_server
from tests.server.test_live import run_rows


def test_a_dropped_connection_resumes_the_episode_and_loses_no_event(fault_server):
    token = new_participant(fault_server, "drop", episodes_per_run=1)

    async def scenario():
        first = SimulatedPage(fault_server.ws_url, token, seed=1)
        await first.open()
        await first.wait_paint(lambda p: p.step >= 20)
        sent = first.press("advice", action=2)
        await answer(first, sent.id)  # on the wire, reached the server
        in_flight = first.press("advice", action=2)
        await asyncio.sleep(0)  # handed to the socket; its ack may not make it back
        unsent = first.press("advice", action=0)
        cut_network(first)  # before the page could send the last press
        await first.close()
        episode = first.on_screen.header["episode"]
        last_painted = max(p.step for p in first.paints.values())

        # The page reconnects within the grace period and sends again what was not acked.
        second = SimulatedPage(fault_server.ws_url, token, seed=2)
        await second.open(resume=True)
        welcome = await second.wait_type("welcome")
        resumed = await second.wait_paint(lambda p: True)
        answers = {}
        for press in (sent, in_flight, unsent):
            if press.id not in acked(first):
                start = len(second.messages)
                resend(second, press)
                reply = await answer(second, press.id, start)
                answers[press.id] = reply["type"], reply.get("code")
        await second.wait_type("training_end", timeout=60)
        await second.close()
        return first, second, welcome, resumed, episode, last_painted, answers, unsent

    first, second, welcome, resumed, episode, last_painted, answers, unsent = asyncio.run(
        scenario()
    )
    assert welcome["resumed"] is True
    # The same episode goes on from the step on screen (or the one after, if it executed
    # before the server saw the connection go).
    assert resumed.header["episode"] == episode and resumed.step >= last_painted
    # The press that never left the page is stored from its second sending; one that had
    # reached the server is refused as a duplicate, not stored twice.
    assert answers[unsent.id] == ("ack", None)
    assert all(a in (("ack", None), ("error", "duplicate")) for a in answers.values())
    runs, episodes, steps, events = run_rows(fault_server.db, token)
    (played,) = episodes[runs[0].id]
    assert played.pauses >= 1 and played.outcome in ("terminated", "truncated")
    assert_steps_have_no_gap(episodes, steps)
    painted = {p.step for page in (first, second) for p in page.paints.values()}
    assert painted <= set(range(played.steps + 1))  # the last frame shows the end state
    stored = Counter(e.client_id for e in events)
    pressed = {p.id for p in first.presses}
    assert set(stored) == pressed and set(stored.values()) == {1}
    assert all(e.accepted and e.episode_id == played.id for e in events)
    # Each press was acked before the drop, or answered when it was sent again.
    assert acked(first) | set(answers) == pressed
    assert acked(first).isdisjoint(answers)


def test_events_in_flight_at_a_reload_are_stored_once(fault_server):
    token = new_participant(fault_server, "reload-events", episodes_per_run=1)

    async def scenario():
        # 100 ms each way: the page leaves after its press reached the server and before the
        # ack can be back.
        first = SimulatedPage(fault_server.ws_url, token, Network(delay=0.1), seed=3)
        await first.open()
        await first.wait_paint(lambda p: p.step >= 20)
        press = first.press("advice", action=2)
        await asyncio.sleep(0.15)
        await first.close()  # the participant reloads
        second = SimulatedPage(fault_server.ws_url, token, seed=4)
        await second.open()
        resumed = await second.wait_paint(lambda p: True)
        await second.wait_type("training_end", timeout=60)
        await second.close()
        return first, press, resumed

    first, press, resumed = asyncio.run(scenario())
    runs, episodes, steps, events = run_rows(fault_server.db, token)
    (played,) = episodes[runs[0].id]
    assert resumed.header["episode"] == 1 and played.pauses == 1
    assert_steps_have_no_gap(episodes, steps)
    # The ack went to the page that had left; the event is stored all the same, once.
    assert [(e.client_id, e.accepted, e.episode_id, e.step) for e in events] == [
        (press.id, True, played.id, press.step)
    ]


def test_a_page_that_goes_silent_pauses_its_episode_within_the_keepalive(tmp_path):
    # No close, no reset: the page stops answering (a network gone quiet, a frozen tab).
    # A keep-alive of 1 s finds the page within 2 s; the page is back 5 s after it froze, well
    # within the grace period.
    server = start_server(tmp_path / "silent.db", ws_keepalive=1.0, grace_period=30.0)
    try:
        token = new_participant(server, "silent", episodes_per_run=1)

        async def scenario():
            first = SimulatedPage(server.ws_url, token, seed=5)
            await first.open()
            await first.wait_paint(lambda p: p.step >= 20)
            first._ws.transport.pause_reading()  # reads nothing more, so answers no ping
            frozen_at = max(p.step for p in first.paints.values())
            episode = first.on_screen.header["episode"]
            await asyncio.sleep(5.0)
            cut_network(first)
            await first.close()
            second = SimulatedPage(server.ws_url, token, seed=6)
            await second.open(resume=True)
            welcome = await second.wait_type("welcome")
            resumed = await second.wait_paint(lambda p: True)
            await second.wait_type("training_end", timeout=60)
            await second.close()
            return welcome, resumed, frozen_at, episode

        welcome, resumed, frozen_at, episode = asyncio.run(scenario())
        assert welcome["resumed"] is True
        # The server found the page gone after at most two keep-alive periods (2 s, 80 steps of
        # 25 ms, give or take a busy machine's 2 s) and paused: the episode waited for the page,
        # it did not play on unseen for 5 s (200 steps, the whole episode) until it came back.
        assert resumed.header["episode"] == episode
        assert frozen_at <= resumed.step <= frozen_at + 160
        runs, episodes, steps, _ = run_rows(server.db, token)
        (played,) = episodes[runs[0].id]
        assert played.pauses == 1 and played.outcome in ("terminated", "truncated")
        assert_steps_have_no_gap(episodes, steps)
    finally:
        server.stop()
