"""The live monitor and the read-only live view: uvicorn on loopback, simulated pages."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import re
import socket
import statistics
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from sqlalchemy import select
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from server.admin import live_view
from server.admin.accounts import create_admin
from server.admin.deps import COOKIE
from server.admin.monitor import step_rate
from server.db.models import Episode, Interaction, Participant, Step, TrainingRun
from server.live.protocol import decode_frame
from server.live.sim_client import Network, OracleBehaviour, SimulatedPage
from server.participants.service import token_hash
from tests.admin.conftest import PASSWORD, USERNAME, log_in
from tests.server.conftest import (
    LiveServer,
    add_study,
    fast_condition,
    join_training,
    start_server,
)
from tests.web.conftest import browser  # noqa: F401 - the headless Chromium fixture

WAIT = 60.0
"""Seconds any condition of these tests may take on a busy machine."""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A study server with an admin account, shared by the module's tests."""
    running = start_server(tmp_path_factory.mktemp("monitor") / "coachable.db")
    running.db.call(create_admin, USERNAME, PASSWORD)
    yield running
    running.stop()


def admin_cookie(server: LiveServer) -> str:
    """A logged-in dashboard session's cookie."""
    with httpx.Client(base_url=server.url, timeout=30) as client:
        assert log_in(client).status_code == 303
        return client.cookies[COOKIE]


def participant_id(server: LiveServer, token: str) -> int:
    """The id of the participant holding ``token``."""
    return server.db.call(
        lambda s: s.scalar(
            select(Participant.id).where(Participant.token_hash == token_hash(token))
        )
    )


class RecordingPage(SimulatedPage):
    """A simulated page that also keeps every frame message it received, in order."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.received: list[bytes] = []

    def _frame(self, data: bytes) -> None:
        self.received.append(data)
        super()._frame(data)


async def eventually(check: Any, timeout: float = WAIT) -> Any:
    """Poll ``check()`` until it returns something truthy; that value."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while True:
        value = await check()
        if value:
            return value
        if loop.time() > deadline:
            raise TimeoutError(f"not within {timeout} s")
        await asyncio.sleep(0.05)


def test_step_rate_counts_from_the_deadline_of_the_first_step_in_the_window():
    # Steps due every 0.2 s from t = 0, each sent 10 ms late: at t = 10.01 the window
    # [5.01, 10.01] holds the 26 steps due at 5.0 ... 10.0, so 25 steps in 5.01 s.
    steps = [(0.2 * k, 0.2 * k + 0.01) for k in range(51)]
    assert step_rate(steps, 10.01) == pytest.approx(25 / 5.01)
    # A stall: no step for the last 3 s, so the rate falls: the 11 steps due at 5.0 ... 7.0
    # went out in the window [5, 10], 10 steps in 5 s.
    stalled = [s for s in steps if s[0] <= 7.0]
    assert step_rate(stalled, 10.0) == pytest.approx(10 / 5.0)
    # The episode's first step went out 80 ms late: the rate is still the 5 steps a second.
    start = [(0.0, 0.08), (0.2, 0.2), (0.4, 0.4), (0.6, 0.6)]
    assert step_rate(start, 0.6) == pytest.approx(5.0)
    assert step_rate([(1.0, 1.0)], 1.5) == 0.0 and step_rate([], 3.0) == 0.0


def test_monitor_lists_two_active_participants_with_episode_step_and_clock(server):
    add_study(
        server.db,
        "monitor",
        fast_condition(
            name="Slow advice", step_wait_ms=200, episodes_per_run=1, interaction_limit=2
        ),
    )
    tokens = [join_training(server.url, "monitor") for _ in range(2)]
    ids = [participant_id(server, t) for t in tokens]
    cookie = admin_cookie(server)
    # One page 2 s ahead with 5 ms each way, one 1.5 s behind with 20 ms each way.
    networks = [Network(offset=2.0, delay=0.005), Network(offset=-1.5, delay=0.02)]

    async def scenario():
        pages = [SimulatedPage(server.ws_url, t, n) for t, n in zip(tokens, networks, strict=True)]
        for page in pages:
            await page.open()
        for page in pages:
            await page.wait_paint(lambda p: p.step >= 3, timeout=WAIT)
        # Three advice presses against a limit of two: two taken, one refused.
        for _ in range(3):
            pages[0].press("advice", action=2)
        await pages[0].wait_for(lambda m: m.get("code") == "interaction_limit", timeout=WAIT)
        async with httpx.AsyncClient(base_url=server.url, cookies={COOKIE: cookie}) as client:
            before = [p.on_screen.header for p in pages]
            response = await client.get("/api/admin/live")
            after = [p.on_screen.header for p in pages]
            await pages[1].close()  # the second participant's network drops

            async def reconnecting():
                rows = (await client.get("/api/admin/live")).json()["participants"]
                row = next(r for r in rows if r["participant_id"] == ids[1])
                return row if row["connection"]["state"] == "reconnecting" else None

            dropped = await eventually(reconnecting)
        await pages[0].close()
        return response, before, after, dropped

    response, before, after, dropped = asyncio.run(scenario())
    assert response.status_code == 200
    rows = {r["participant_id"]: r for r in response.json()["participants"]}
    assert set(ids) <= set(rows)
    for pid, low, high, network in zip(ids, before, after, networks, strict=True):
        row = rows[pid]
        assert row["study"] == "monitor" and row["condition"] == "Slow advice"
        assert row["page"]["kind"] == "training" and row["page"]["index"] == 3
        assert (row["phase"], row["run"], row["runs"]) == ("training", 1, 1)
        assert (row["episode"], row["episodes"]) == (1, 1) and row["running"]
        # The server is at the step the page painted, or one it has sent but not yet painted.
        assert low["step"] <= row["step"] <= high["step"] + 1
        assert row["frames"]["sent"] >= row["step"] + 1
        # 200 ms steps: at most 5 steps a second (deadlines never come faster).
        assert 0 < row["step_rate"] <= 5.0 + 1e-9
        health = row["connection"]
        assert health["state"] == "connected"
        # The round trip is at least the two one-way delays; the offset is the page's clock.
        assert health["rtt_min_ms"] >= 2000 * network.delay
        assert health["rtt_recent_ms"] >= health["rtt_min_ms"]
        assert health["offset_ms"] == pytest.approx(1000 * network.offset, abs=10.0)
        assert row["lateness_p99_ms"] is not None
        assert row["links"]["live"] == f"/admin/live/{pid}"
    first = rows[ids[0]]
    assert first["interactions"]["advice"] == 2 and first["refused"] == 1
    assert rows[ids[1]]["interactions"]["advice"] == 0 and rows[ids[1]]["refused"] == 0
    # The page that went away: its session waits out the 3 s grace period.
    assert 0 < dropped["connection"]["grace_left"] <= 3.0


def test_the_watching_pages_and_sockets_refuse_anyone_not_logged_in(server):
    with httpx.Client(base_url=server.url, timeout=30) as client:
        assert client.get("/api/admin/live").status_code == 401
        for path in ("/admin/monitor", "/admin/live/1"):
            response = client.get(path, follow_redirects=False)
            assert response.status_code == 303 and response.headers["location"] == "/admin/login"
    cookie = admin_cookie(server)
    url = f"ws://127.0.0.1:{server.port}/ws/admin/live/1"

    async def refused(headers: dict[str, str]) -> tuple[int, str]:
        async with connect(url, additional_headers=headers) as ws:
            with pytest.raises(ConnectionClosed) as closed:
                await ws.recv()
        return closed.value.rcvd.code, closed.value.rcvd.reason

    async def scenario():
        return [
            await refused({}),
            await refused({"Cookie": f"{COOKIE}=forged-cookie-value"}),
            # A page of another site may not use the researcher's cookie.
            await refused({"Cookie": f"{COOKIE}={cookie}", "Origin": "http://evil.example"}),
        ]

    for code, reason in asyncio.run(scenario()):
        assert code == 1008 and "log in" in reason

    # Logged in, watching someone who is still on the consent page: the view waits for them.
    add_study(server.db, "idle", fast_condition())
    joined = httpx.post(f"{server.url}/api/studies/idle/participants", json={"language": "en"})
    waiting = participant_id(server, joined.json()["token"])

    async def idle():
        async with connect(
            f"ws://127.0.0.1:{server.port}/ws/admin/live/{waiting}",
            additional_headers={"Cookie": f"{COOKIE}={cookie}"},
        ) as ws:
            return json.loads(await asyncio.wait_for(ws.recv(), WAIT))

    assert asyncio.run(idle()) == {"type": "idle"}


def test_live_view_mirrors_the_participants_frames_and_interactions(server):
    add_study(server.db, "mirror", fast_condition(name="Mirror", step_wait_ms=50))
    token = join_training(server.url, "mirror")
    pid = participant_id(server, token)
    cookie = admin_cookie(server)
    url = f"ws://127.0.0.1:{server.port}/ws/admin/live/{pid}"

    async def scenario():
        page = RecordingPage(server.ws_url, token, Network(delay=0.002))
        await page.open()
        await page.wait_paint(lambda p: p.step >= 2, timeout=WAIT)
        texts: list[dict[str, Any]] = []
        frames: list[bytes] = []
        async with connect(
            url, additional_headers={"Cookie": f"{COOKIE}={cookie}"}, max_size=2**22
        ) as ws:
            pressed = None
            while len(frames) < 40 or not any(m["type"] == "interaction" for m in texts):
                data = await asyncio.wait_for(ws.recv(), WAIT)
                if isinstance(data, bytes):
                    frames.append(data)
                    if len(frames) == 10:
                        pressed = page.press("advice", action=0)
                else:
                    texts.append(json.loads(data))
            # Read-only: whatever the view sends closes it and reaches no session.
            await ws.send(json.dumps({"type": "reset", "t": page.browser_time() * 1000}))
            with pytest.raises(ConnectionClosed) as closed:
                while True:
                    await asyncio.wait_for(ws.recv(), WAIT)
        last = decode_frame(frames[-1])[0]["seq"]

        async def caught_up():
            return any(decode_frame(f)[0]["seq"] >= last for f in page.received)

        await eventually(caught_up)
        await page.close()
        return page, texts, frames, pressed, closed.value.rcvd

    page, texts, frames, pressed, close = asyncio.run(scenario())
    assert [m["type"] for m in texts[:3]] == ["watching", "welcome", "run_start"]
    assert texts[1]["participant"] and texts[1]["env"] == "mountain_car"
    # The view's frames are the very messages the participant was sent, in the same order.
    start = page.received.index(frames[0])
    assert page.received[start : start + len(frames)] == frames
    headers = [decode_frame(f)[0] for f in frames]
    seqs = [h["seq"] for h in headers]
    assert seqs == list(range(seqs[0], seqs[0] + len(frames)))
    steps = [(h["episode"], h["step"]) for h in headers]
    assert steps == sorted(steps)
    # The advice appears in the view with the step the participant saw.
    (advice,) = [m for m in texts if m["type"] == "interaction"]
    assert (advice["kind"], advice["action"], advice["step"]) == ("advice", 0, pressed.step)
    assert advice["accepted"] and advice["episode"] == 1
    assert (close.code, close.reason) == (1008, "the live view is read-only")
    assert not any(m.get("outcome") == "reset" for m in page.messages)
    assert [i.kind for i in server.db.call(interactions_of, token)] == ["advice"]


def interactions_of(session: Any, token: str) -> list[Interaction]:
    """Every interaction stored for the participant holding ``token``."""
    return list(
        session.scalars(
            select(Interaction)
            .join(TrainingRun, TrainingRun.id == Interaction.run_id)
            .join(Participant, Participant.id == TrainingRun.participant_id)
            .where(Participant.token_hash == token_hash(token))
        )
    )


def sent_times(session: Any, token: str, first: int) -> list[float]:
    """When the frames of the participant's first episode went out, from step ``first`` on."""
    episode = session.scalar(
        select(Episode.id)
        .join(TrainingRun, TrainingRun.id == Episode.run_id)
        .join(Participant, Participant.id == TrainingRun.participant_id)
        .where(Participant.token_hash == token_hash(token))
        .order_by(Episode.id)
    )
    return list(
        session.scalars(
            select(Step.t_sent)
            .where(Step.episode_id == episode, Step.index >= first)
            .order_by(Step.index)
        )
    )


def stalled_viewer(server: LiveServer, path: str, cookie: str) -> socket.socket:
    """A live view that completes the handshake and then never reads a byte."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", server.port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Cookie: {COOKIE}={cookie}\r\n\r\n"
        ).encode()
    )
    response = b""
    while b"\r\n\r\n" not in response:  # the handshake only, one byte at a time
        response += sock.recv(1)
    assert response.startswith(b"HTTP/1.1 101"), response
    return sock


def test_a_viewer_that_never_reads_does_not_slow_the_participant(server, monkeypatch):
    step_wait = 0.05
    # The viewer never reads, and its network is stuck: on loopback the kernel would take
    # megabytes before a send blocked, so the sends to this viewer are made to hang at once.
    released = threading.Event()

    async def stuck(view: Any, data: str | bytes) -> None:
        while not released.is_set():
            await asyncio.sleep(0.05)

    monkeypatch.setattr(live_view.LiveView, "send", stuck)
    add_study(server.db, "stall", fast_condition(name="Stall", step_wait_ms=50))
    token = join_training(server.url, "stall")
    pid = participant_id(server, token)
    cookie = admin_cookie(server)
    hub = server.app.state.hub

    async def scenario():
        page = RecordingPage(server.ws_url, token)
        await page.open()
        await page.wait_paint(lambda p: p.step >= 2, timeout=WAIT)
        sock = stalled_viewer(server, f"/ws/admin/live/{pid}", cookie)

        async def overflowing():
            session = hub.sessions.get(pid)
            return session is not None and any(v.dropped > 0 for v in session.viewers)

        # Its socket is full and its queue drops frames: the view is stuck for good.
        await eventually(overflowing)
        stuck_at = page.on_screen.step
        await page.wait_paint(lambda p: p.step >= stuck_at + 41, timeout=WAIT)
        queued = [v.queue.qsize() for v in hub.sessions[pid].viewers]
        released.set()
        sock.close()
        await page.close()

        async def written():  # the writer stores steps in batches
            times = await asyncio.to_thread(server.db.call, sent_times, token, stuck_at)
            return times if len(times) >= 41 else None

        return page, stuck_at, queued, await eventually(written)

    page, stuck_at, queued, times = asyncio.run(scenario())
    assert queued and all(n <= 32 for n in queued), "a viewer's queue stays bounded"
    # Every step reached the participant, none skipped, while the view was stuck.
    received = sorted({decode_frame(f)[0]["step"] for f in page.received})
    assert set(range(stuck_at, stuck_at + 41)) <= set(received)

    # The steps kept the condition's pace: the typical gap between two is the step wait.
    gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
    assert len(gaps) >= 40
    assert statistics.median(gaps) == pytest.approx(step_wait, rel=0.1)


def test_the_live_view_in_chromium_shows_the_participants_screen_and_presses(
    server: LiveServer,
    browser: Any,  # noqa: F811
) -> None:
    add_study(server.db, "watched", fast_condition(step_wait_ms=100, episodes_per_run=1))
    token = join_training(server.url, "watched")
    pid = participant_id(server, token)
    behaviour = OracleBehaviour("mountain_car", ("advice",), 0.2, seed=3)
    page = SimulatedPage(server.ws_url, token, behaviour=behaviour, seed=3)
    stop = threading.Event()

    async def participate():
        await page.open()
        while not stop.is_set():
            await asyncio.sleep(0.05)
        await page.close()

    participant = threading.Thread(target=asyncio.run, args=(participate(),), daemon=True)
    participant.start()
    context = browser.new_context()
    try:
        context.add_cookies([{"name": COOKIE, "value": admin_cookie(server), "url": server.url}])
        view = context.new_page()
        view.set_default_timeout(WAIT * 1000)
        view.goto(f"{server.url}/admin/live/{pid}")
        # Where each badge of a press appears, against the frame's canvas, as it comes.
        view.evaluate(
            """() => {
              window.badgeBoxes = [];
              const canvas = document.getElementById("canvas");
              new MutationObserver((changes) => {
                for (const c of changes) for (const n of c.addedNodes) {
                  const [b, f] = [n.getBoundingClientRect(), canvas.getBoundingClientRect()];
                  window.badgeBoxes.push({ badge: [b.left, b.top, b.right, b.bottom],
                                           canvas: [f.left, f.top, f.right, f.bottom] });
                }
              }).observe(document.getElementById("badges"), { childList: true });
            }"""
        )
        step = view.get_by_test_id("hud-step")
        step.filter(has_text=re.compile(r"^\d+$")).wait_for()
        first = int(step.inner_text())
        # The participant's steps go on in the view, on a canvas the size of the env's frames.
        deadline = time.monotonic() + WAIT
        while int(step.inner_text() or first) == first:
            assert time.monotonic() < deadline, "the view's step did not move"
            view.wait_for_timeout(50)
        assert view.locator("#canvas").evaluate("c => [c.width, c.height]") == [600, 400]
        assert re.match(r"[1-9]\d* received", view.locator("#hud-frames").inner_text())
        # The oracle's advice appears among the interactions, as the participant pressed it.
        view.locator("#events li").first.wait_for()
        assert "advice" in view.locator("#events li").first.inner_text()
        # Its badge flashes beside the frame, never on it (where it hid the car's flag).
        view.wait_for_function("() => window.badgeBoxes.length > 0")
        for box in view.evaluate("() => window.badgeBoxes"):
            left, top, right, bottom = box["badge"]
            c_left, c_top, c_right, c_bottom = box["canvas"]
            assert right > left and bottom > top, "the badge is shown"
            overlaps = left < c_right and right > c_left and top < c_bottom and bottom > c_top
            assert not overlaps, box
        assert not [m for m in page.messages if m["type"] == "error"]
    finally:
        context.close()
        stop.set()
        participant.join(WAIT)
