"""The training page's playout buffer in real Chromium (web/static/playout.js): its arithmetic
with numbers worked out by hand."""

from __future__ import annotations

import math
from typing import Any

from tests.web.browsing import new_tab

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
