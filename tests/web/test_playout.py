"""The training page's playout buffer in real Chromium (web/static/playout.js).

Its arithmetic with numbers worked out by hand, then two participants behind a proxy that
delays every chunk by 120 ± 30 ms: one in a condition with ``playout = "off"``, who sees each
frame as soon as it is decoded, one with ``"adaptive"``, whose page holds each frame until its
send time, mapped onto the page's clock, plus the delay its jitter needs, never more than
``playout_max_ms``. What the stutter costs on screen is measured by ``benchmarks/playout.py``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import Any

import pytest

from tests.server.conftest import add_study, fast_condition, join_training
from tests.web.browsing import new_tab
from tests.web.jitter_proxy import JitterProxy
from tests.web.painting import RECORD_PAINTS, PageRecord, page_record

STEP_WAIT_MS = 50
PLAYOUT_MAX_MS = 40
PAINTS = 60
"""Frames each page paints before the test looks (3 s of steps)."""

ARITHMETIC = """
async () => {
  const { Playout, jitterDelay } = await import("/static/playout.js");
  const header = (step, episode = 1) => ({ phase: "training", run: 1, episode, step });
  // Latenesses 10..13 ms and one of 50: the 95th percentile of five is the highest.
  const delays = [jitterDelay([10, 12, 11, 50, 13], 100), jitterDelay([10, 12, 11, 50, 13], 30),
    jitterDelay([5, 5, 5], 68), jitterDelay([], 68)];
  const off = new Playout(null);
  const offDue = off.schedule(1000, 900, off.arrive(header(1))).due;
  // Steps sent every 68 ms (at 0, 68, 136, ... on the page's clock), decoded 20, 60, 30 ms
  // after: from the second, each waits for the quickest lateness (20) plus the jitter delay.
  const buffer = new Playout(68);
  const plan = [[0, 20], [1, 60], [2, 30], [2, 25], [0, 40]];
  const episodes = [1, 1, 1, 1, 2];
  const scheduled = plan.map(([step, late], i) => {
    const sent = 68 * i;
    const atOnce = buffer.arrive(header(step, episodes[i]));
    return { atOnce, ...buffer.schedule(sent + late, sent, atOnce) };
  });
  const unsynced = new Playout(68).schedule(500, null, false).due;
  return { delays, offDue, scheduled, unsynced };
}
"""


def test_the_buffer_delays_by_the_recent_jitter_within_its_bound(
    web_server: Any, browser: Any
) -> None:
    page = new_tab(browser, "en")
    page.goto(f"{web_server.url}/")
    got = page.evaluate(ARITHMETIC)
    page.context.close()

    at_once = -math.inf
    assert got["delays"] == [40, 30, 0, 0]
    assert got["offDue"] == at_once  # off paints every frame at once
    first, second, third, answer, next_episode = got["scheduled"]
    # Step 0 comes at once; its lateness (20) is the first sample.
    assert first == {"atOnce": True, "due": at_once, "delay": 0}
    # Latenesses [20, 60]: delay min(68, 60 - 20) = 40, due 68 + 20 + 40.
    assert second == {"atOnce": False, "due": 128, "delay": 40}
    # [20, 60, 30]: the 95th percentile is still 60; due 136 + 20 + 40.
    assert third == {"atOnce": False, "due": 196, "delay": 40}
    # Step 2 again (the answer to advice): at once.
    assert answer["atOnce"] and answer["due"] == at_once
    # A new episode's step 0: at once.
    assert next_episode["atOnce"] and next_episode["due"] == at_once
    assert got["unsynced"] == at_once  # before the clocks are compared: at once


@pytest.fixture(scope="module")
def proxy(web_server: Any) -> Iterator[JitterProxy]:
    """120 ± 30 ms each way between Chromium and the server."""
    running = JitterProxy(web_server.port, delay_ms=120, jitter_ms=30, seed=1).start()
    yield running
    running.stop()


def open_training(browser: Any, base_url: str, slug: str, token: str) -> Any:
    page = new_tab(browser, "en")
    page.context.add_cookies(
        [{"name": f"coachable-{slug}", "value": token, "url": f"{base_url}/s/{slug}"}]
    )
    page.add_init_script(RECORD_PAINTS)
    page.goto(f"{base_url}/s/{slug}")
    return page


def wait_for_paints(pages: list[Any], n: int, seconds: float = 60.0) -> list[PageRecord]:
    """What each page recorded once each has painted ``n`` frames of the episode."""
    deadline = time.monotonic() + seconds
    while True:
        records = [page_record(page) for page in pages]
        if all(len(r.paints) >= n for r in records):
            return records
        if time.monotonic() > deadline:
            raise AssertionError(f"painted {[len(r.paints) for r in records]} frames, not {n}")
        pages[0].wait_for_timeout(200)


def stored_paints(db: Any, token: str) -> dict[int, float]:
    """The paint times (browser clock, ms) the server stored, by frame seq, of the open
    episode's steps written so far."""
    from sqlalchemy import select

    from server.db.models import Episode, Step, TrainingRun
    from server.participants.service import participant_by_token

    def load(session: Any) -> dict[int, float]:
        participant = participant_by_token(session, token)
        runs = select(TrainingRun.id).where(TrainingRun.participant_id == participant.id)
        episodes = select(Episode.id).where(Episode.run_id.in_(runs))
        rows = session.execute(
            select(Step.frame_seq, Step.t_shown_browser).where(
                Step.episode_id.in_(episodes), Step.t_shown_browser.is_not(None)
            )
        )
        return {seq: t * 1000.0 for seq, t in rows}

    return db.call(load)


def test_behind_a_jittery_network_adaptive_paints_at_the_send_time_and_off_at_once(
    web_server: Any, browser: Any, proxy: JitterProxy
) -> None:
    tokens = {}
    for mode in ("off", "adaptive"):
        slug = f"web-playout-{mode}"
        add_study(
            web_server.db,
            slug,
            fast_condition(
                step_wait_ms=STEP_WAIT_MS,
                episodes_per_run=1,
                countdown_s=0.5,
                playout=mode,
                playout_max_ms=PLAYOUT_MAX_MS,
            ),
        )
        tokens[mode] = join_training(web_server.url, slug)
    base = f"http://127.0.0.1:{proxy.port}"
    pages = {m: open_training(browser, base, f"web-playout-{m}", t) for m, t in tokens.items()}
    wait_for_paints([pages["off"], pages["adaptive"]], PAINTS)
    time.sleep(1.5)  # the reports reach the server, and its writer stores them
    stored = {mode: stored_paints(web_server.db, token) for mode, token in tokens.items()}
    # Read after the server: the page knew of each paint before the server did.
    off, adaptive = page_record(pages["off"]), page_record(pages["adaptive"])
    for page in pages.values():
        page.context.close()

    for record in (off, adaptive):
        # The page's own account agrees with what it drew and reported.
        assert [p["seq"] for p in record.paints] == [r["seq"] for r in record.shown]
        assert [p["painted"] for p in record.paints] == [r["t"] for r in record.shown]

    # Off: every frame is painted at the first display refresh after it was decoded (its due
    # time is -Infinity, which the record's JSON holds as null).
    assert all(p["due"] is None and p["delay"] == 0 for p in off.paints)

    # Adaptive: the episode's first frame at once, then each at its time, never early, and
    # never held longer than playout_max_ms after it was decoded.
    first, *rest = adaptive.paints
    assert first["step"] == 0 and first["due"] is None
    assert all(p["due"] is not None for p in rest)
    assert all(p["painted"] >= p["due"] for p in rest)
    assert all(0 <= p["delay"] <= PLAYOUT_MAX_MS for p in rest)
    held = [max(0.0, p["due"] - p["ready"]) for p in rest]
    assert max(held) <= PLAYOUT_MAX_MS
    # The network's jitter was there to absorb: frames waited for their time (those that came
    # later than the delay covers are painted at once).
    assert sum(h > 0 for h in held) >= len(held) / 5
    assert max(p["delay"] for p in rest) > 5

    # The credit stays exact: the server stored the paint times the page reported.
    for mode, record in (("off", off), ("adaptive", adaptive)):
        reported = {r["seq"]: r["t"] for r in record.shown}
        assert stored[mode], mode
        for seq, t in stored[mode].items():
            assert t == pytest.approx(reported[seq], abs=0.01), (mode, seq)
