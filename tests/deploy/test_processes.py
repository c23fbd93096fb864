"""One dashboard over two `coachable serve` processes on one PostgreSQL, behind deploy/nginx.conf.

A participant trains on one process (A); a researcher whose browser the proxy sends to the other
(B) sees them in B's monitor, named with A, watches A's frames through B's live view (B relays
A's live view over A's internal address with a signed token), and cannot withdraw them through
B while A trains them. A is then killed mid-episode: its sessions leave B's monitor once its
heartbeat is stale, and the participant's reload reaches B and resumes from the checkpoint with
every acknowledged event stored. The processes share a database only on PostgreSQL, so the
module runs in ``make test-postgres`` (``scripts/postgres-test.sh``) and is skipped otherwise.
"""

from __future__ import annotations

import asyncio
import functools
import json
import os
import secrets
import signal
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from sqlalchemy import select
from websockets.asyncio.client import connect

from server.admin.accounts import create_admin
from server.admin.deps import COOKIE
from server.db.models import Checkpoint, Participant
from server.live import sim_client
from server.live.protocol import decode_frame
from server.live.sim_client import OracleBehaviour, SimulatedPage
from server.participants.service import token_hash
from server.studies.spec import EvaluationSpec, StudySpec
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf, log_in
from tests.database import ON_POSTGRES
from tests.deploy.test_proxy import Proxy, running_proxy
from tests.faults.conftest import acked, assert_steps_have_no_gap
from tests.faults.test_sigkill import children, gone
from tests.server.conftest import fast_condition, join_training
from tests.server.test_live import run_rows

pytestmark = pytest.mark.skipif(
    not ON_POSTGRES,
    reason="several server processes share a PostgreSQL database (make test-postgres)",
)

SLUG = "processes"
STALE_S = 3.0
"""The processes' ``presence_stale_s``: a killed process's sessions leave the monitor after it."""
WAIT = 90.0


@pytest.fixture(scope="module")
def proxy(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proxy]:
    # 50 ms steps: an episode lasts seconds, long enough to watch it and to kill a process in it.
    study = StudySpec(
        slug=SLUG,
        name=SLUG,
        condition_order="fixed",
        conditions=[fast_condition(episodes_per_run=3, runs=1, step_wait_ms=50)],
        evaluation=EvaluationSpec(episodes=0),
    )
    settings = {
        "COACHABLE_INTERNAL_SECRET": secrets.token_hex(32),
        "COACHABLE_PRESENCE_STALE_S": str(STALE_S),
        "COACHABLE_PRESENCE_INTERVAL_S": "0.5",
    }
    with running_proxy(tmp_path_factory.mktemp("processes"), study, settings) as running:
        running.db.call(create_admin, USERNAME, PASSWORD)
        yield running


def participant_of(proxy: Proxy, token: str) -> tuple[int, str]:
    """The participant's id and code."""
    return proxy.db.call(
        lambda s: tuple(
            s.execute(
                select(Participant.id, Participant.code).where(
                    Participant.token_hash == token_hash(token)
                )
            ).one()
        )
    )


def new_participant(proxy: Proxy) -> tuple[str, str, int, str]:
    """A participant who joined through the proxy: routing cookie, token, id, code."""
    with proxy.browser() as browser:
        browser.get(f"/s/{SLUG}")
        route = browser.cookies["coachable_route"]
        token = join_training(proxy.url, SLUG, client=browser)
    return (route, token, *participant_of(proxy, token))


def routed(proxy: Proxy, route: str) -> functools.partial:
    """``connect`` as the participant's browser makes it: the routing cookie, the test's CA."""
    headers = {"Cookie": f"coachable_route={route}"}
    return functools.partial(connect, ssl=proxy.tls, additional_headers=headers)


def researcher_on(proxy: Proxy, upstream: str) -> tuple[httpx.Client, str]:
    """A researcher's browser that the proxy sends to ``upstream``, logged in; and its route.

    The proxy picks the process by hashing the routing cookie: try fresh ones until one lands
    on ``upstream`` (half of them do)."""
    for _ in range(40):
        route = secrets.token_hex(16)
        client = proxy.browser()
        client.cookies.set("coachable_route", route, domain="127.0.0.1")
        assert client.get("/api/health").status_code == 200
        (line,) = proxy.served(route, "/api/health", 1)
        if line["upstream"] == upstream:
            assert log_in(client).status_code == 303
            client.headers["X-CSRF-Token"] = form_csrf(client.get("/admin").text)
            return client, route
        client.close()
    pytest.fail(f"no routing cookie reached {upstream}")


def holder(proxy: Proxy, pid: int) -> str:
    """The upstream (``127.0.0.1:port``) whose heartbeat names the participant, once one does."""
    from server.live.presence import sessions_elsewhere

    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        held = proxy.db.call(sessions_elsewhere, None, time.time() - STALE_S, pid)
        if held:
            return held[0].process.address.removeprefix("http://")
        time.sleep(0.2)
    pytest.fail(f"no process published participant {pid}")


def monitor(client: httpx.Client) -> dict[int, dict[str, Any]]:
    """The monitor's rows, by participant."""
    r = client.get("/api/admin/live")
    assert r.status_code == 200, r.text
    return {row["participant_id"]: row for row in r.json()["participants"]}


def test_the_dashboard_of_one_process_shows_watches_and_guards_a_session_of_the_other(
    proxy, monkeypatch
):
    route, token, pid, code = new_participant(proxy)
    monkeypatch.setattr(sim_client, "connect", routed(proxy, route))

    async def scenario():
        page = SimulatedPage(proxy.ws_url, token)
        await page.open()
        await page.wait_paint(lambda p: p.step >= 5, WAIT)
        a = await asyncio.to_thread(holder, proxy, pid)
        b = next(u for u in proxy.upstreams if u != a)
        client, researcher_route = await asyncio.to_thread(researcher_on, proxy, b)
        try:
            row = (await asyncio.to_thread(monitor, client))[pid]
            # The researcher's live view, through the proxy to B, which relays A's.
            headers = {
                "Cookie": f"coachable_route={researcher_route}; {COOKIE}={client.cookies[COOKIE]}"
            }
            view_url = proxy.ws_url.replace("/ws/live", f"/ws/admin/live/{pid}")
            texts, frames = [], []
            async with connect(view_url, ssl=proxy.tls, additional_headers=headers) as view:
                while len(frames) < 20:
                    data = await asyncio.wait_for(view.recv(), WAIT)
                    if isinstance(data, bytes):
                        frames.append(decode_frame(data)[0])
                    else:
                        texts.append(json.loads(data))
            refused = await asyncio.to_thread(
                client.request, "DELETE", f"/api/admin/participants/{pid}", json={"code": code}
            )
            return a, b, row, texts, frames, refused, dict(page.paints)
        finally:
            client.close()
            await page.close()

    a, b, row, texts, frames, refused, paints = asyncio.run(scenario())
    # The monitor served by B lists the participant training on A, and names A.
    assert row["process"]["address"] == f"http://{a}" and a in row["process"]["name"]
    assert row["code"] == code and row["study"] == SLUG and row["step"] is not None
    assert row["page"]["kind"] == "training" and row["age_s"] < STALE_S
    # B's live view says it relays A, then carries A's own live view: the welcome and frames.
    types = [t["type"] for t in texts]
    assert types[0] == "relayed" and texts[0]["process"]["address"] == f"http://{a}"
    assert "watching" in types and "welcome" in types and "idle" not in types
    seqs = [f["seq"] for f in frames]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    # They are the frames A sent the participant: the same steps under the same numbers.
    common = [f for f in frames if f["seq"] in paints]
    assert common, (seqs, sorted(paints)[-5:])
    assert all(paints[f["seq"]].step == f["step"] for f in common)
    # Withdrawing them through B while A trains them is refused, and nothing is deleted.
    assert refused.status_code == 409 and "training right now" in refused.json()["detail"]
    assert participant_of(proxy, token) == (pid, code)
    served = proxy.served(route, "/ws/live", 1)
    assert {line["upstream"] for line in served if line["path"] == "/ws/live"} == {a}


def test_a_killed_process_leaves_the_monitor_and_its_participant_resumes_on_the_other(
    proxy, monkeypatch
):
    route, token, pid, code = new_participant(proxy)
    monkeypatch.setattr(sim_client, "connect", routed(proxy, route))
    behaviour = OracleBehaviour("mountain_car", ("advice",), 0.3, seed=3)

    async def before():
        page = SimulatedPage(proxy.ws_url, token, behaviour=behaviour, seed=3)
        await page.open()
        a = await asyncio.to_thread(holder, proxy, pid)
        b = next(u for u in proxy.upstreams if u != a)
        client, _ = await asyncio.to_thread(researcher_on, proxy, b)
        # Mid-episode, after the first episode's checkpoint.
        await page.wait_paint(lambda p: p.header["episode"] >= 2 and p.step >= 5, WAIT)
        # B shows A's figures as of A's last heartbeat, which may still be of the countdown.
        deadline = time.monotonic() + WAIT
        while True:
            listed = (await asyncio.to_thread(monitor, client)).get(pid, {})
            if (listed.get("episode") or 0) >= 2 or time.monotonic() > deadline:
                break
            await asyncio.sleep(0.2)
        server = proxy.servers[proxy.upstreams.index(a)]
        workers = children(server.pid)
        os.kill(server.pid, signal.SIGKILL)
        cut = acked(page)
        await page.close()
        # B keeps A's sessions until A's heartbeat is stale, then drops them.
        killed, deadline = time.monotonic(), time.monotonic() + WAIT
        while True:
            rows = await asyncio.to_thread(monitor, client)
            if not any(r["process"]["address"] == f"http://{a}" for r in rows.values()):
                break
            assert time.monotonic() < deadline, rows
            await asyncio.sleep(0.2)
        vanished = time.monotonic() - killed
        # The participant reloads: the proxy finds A gone and sends them to B.
        again = SimulatedPage(proxy.ws_url, token, seed=4)
        await again.open()
        start = await again.wait_type("run_start", timeout=WAIT)
        moved = (await asyncio.to_thread(monitor, client))[pid]
        await again.wait_type("training_end", timeout=3 * WAIT)
        await again.close()
        client.close()
        return a, b, listed, server, workers, cut, vanished, start, moved

    a, b, listed, server, workers, cut, vanished, start, moved = asyncio.run(before())
    server.wait(30)
    assert listed["process"]["address"] == f"http://{a}" and listed["episode"] >= 2
    assert vanished < STALE_S + 3  # a heartbeat interval and a look of the monitor later
    assert moved["process"]["address"] == f"http://{b}"
    # A's workers notice their server is gone and exit.
    deadline = time.monotonic() + 30
    while not all(gone(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert workers and all(gone(w) for w in workers)

    runs, episodes, steps, events = run_rows(proxy.db, token)
    (run,) = runs
    checkpoint = proxy.db.call(
        lambda s: s.scalar(
            select(Checkpoint.episodes_done)
            .where(Checkpoint.run_id == run.id)
            .order_by(Checkpoint.id.desc())
            .limit(1)
        )
    )
    # Resumed from the last checkpoint A stored (episode 1 at least), and completed on B.
    assert start["episodes_done"] >= 1
    assert run.status == "completed" and run.episodes_done == 3 and checkpoint >= 1
    assert [e.number for e in episodes[run.id] if e.counted] == [1, 2, 3]
    assert [e.outcome for e in episodes[run.id]].count("interrupted") <= 1
    # Every event A acknowledged is in the database: committed before its ack went out.
    assert cut and cut <= {e.client_id for e in events if e.accepted}
    assert_steps_have_no_gap(episodes, steps)
    proxy.served(route, "/ws/live", 2)
    # nginx names every process it tried: A refused the reload's connection, B took it.
    assert socket_upstreams(proxy, route) == [[a], [a, b]]


def socket_upstreams(proxy: Proxy, route: str) -> list[list[str]]:
    """The processes nginx tried for each live WebSocket of one routing cookie, in order."""
    found = []
    for line in proxy.access_log.read_text().splitlines():
        if f"route={route} " in line and '"GET /ws/live ' in line:
            tried = line.split(" upstream=", 1)[1].split(" time=", 1)[0]
            found.append([u.strip() for u in tried.split(",")])
    return found
