"""What a page produces by itself is held to what it can produce: a pong answers a ping the
server sent, and a page reports at most the frames it was sent. Past that each message is
refused like any other, and a flood of them is closed with 1008 while another participant's
frames go on."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import pytest

from server.live.connection import ABUSE, SHOWN_SLACK
from server.live.sim_client import OracleBehaviour
from tests.hostile.conftest import BackgroundPage, RawPage
from tests.server.conftest import LiveServer, add_study, fast_condition, join_training, start_server


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServer, BackgroundPage]]:
    """A server at the default limits, with a well-behaved participant training."""
    server = start_server(tmp_path_factory.mktemp("reports") / "coachable.db")
    add_study(server.db, "reports", fast_condition(episodes_per_run=10))
    add_study(server.db, "calm", fast_condition(episodes_per_run=10))
    token = join_training(server.url, "calm")
    behaviour = OracleBehaviour("mountain_car", ("advice",), 0.1, seed=5)
    other = BackgroundPage(server.ws_url, token, behaviour=behaviour, seed=5)
    other.run(other.page.open())
    other.run(other.page.wait_paint(lambda p: True))
    yield server, other
    other.stop()
    server.stop()


def refusals_until_closed(page: RawPage, messages: list[dict]) -> tuple[list[dict], object]:
    """Send ``messages`` back to back; the refusals read until the socket closes."""
    page.send_all(messages)
    refused: list[dict] = []

    def record(message: dict) -> bool:
        if message["type"] == "error":
            refused.append(message)
        return False

    return refused, page.wait(record)


def test_pongs_that_answer_no_ping_are_refused_and_a_flood_of_them_closed(server):
    live, other = server
    seen_before = max(other.page.paints)
    page = RawPage(live.ws_url, join_training(live.url, "reports"))
    page.open()
    page.wait(lambda m: m["type"] == "frame")
    t = time.time() * 1000.0
    one = page.send(json.dumps({"type": "pong", "id": 10**9, "t": t}))
    assert one.error["code"] == "bad_message" and "answers no ping" in one.error["message"]
    flood = [{"type": "pong", "id": 10**9 + i, "t": t} for i in range(1, 400)]
    refused, end = refusals_until_closed(page, flood)
    assert (end.close_code, end.close_reason) == (1008, ABUSE)
    assert 100 <= len(refused) < 400 and {r["code"] for r in refused} == {"bad_message"}
    # The other participant's frames went on.
    other.run(other.page.wait_paint(lambda p: p.seq > seen_before + 5, timeout=60))


def test_more_paint_reports_than_frames_are_refused_and_a_flood_of_them_closed(server):
    live, _ = server
    page = RawPage(live.ws_url, join_training(live.url, "reports"))
    page.open()
    frame = page.wait(lambda m: m["type"] == "frame").message
    t = time.time() * 1000.0
    report = {"type": "shown", "seq": frame["seq"], "t": t}
    # As many reports as frames were sent and a few more pass (a page that came back reports
    # frames of its last connection); the rest are refused.
    refused, end = refusals_until_closed(page, [report] * (len(page.headers) + SHOWN_SLACK + 400))
    assert (end.close_code, end.close_reason) == (1008, ABUSE)
    assert refused and {r["code"] for r in refused} == {"bad_message"}
    assert "more paint reports than" in refused[0]["message"]
