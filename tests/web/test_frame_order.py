"""A frame whose decoding finishes late is never painted over a newer one, in real Chromium.

Every third frame of a Mountain Car episode takes three steps to decode (the page's
``createImageBitmap`` is held back by an init script), so the frames after it are decoded and
painted first. The page must then drop the late one: paint and report the frames in the order
of their seq only, so that what the server counts as shown is what the participant saw.
"""

from __future__ import annotations

import time
from typing import Any

from tests.server.conftest import add_study, fast_condition, join_training
from tests.web.browsing import new_tab
from tests.web.painting import RECORD_PAINTS, page_record, slow_decodes, stored_episodes

SLUG = "web-frame-order"
STEP_WAIT_MS = 30
SLOW_MS = 3 * STEP_WAIT_MS


def strictly_increasing(values: list[Any]) -> bool:
    return all(a < b for a, b in zip(values, values[1:], strict=False))


def wait_for_episode(db: Any, token: str, seconds: float = 60.0) -> dict[str, Any]:
    """The participant's first training episode, once it is closed and counted."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        episodes = stored_episodes(db, token)
        if episodes:
            return episodes[0]
        time.sleep(0.2)
    raise AssertionError("the episode did not end")


def test_a_frame_decoded_after_a_newer_one_is_dropped_not_painted(
    web_server: Any, browser: Any
) -> None:
    # Episode 1 of at most 200 steps is read while episode 2 runs.
    add_study(
        web_server.db,
        SLUG,
        fast_condition(step_wait_ms=STEP_WAIT_MS, episodes_per_run=2, countdown_s=0.5),
    )
    token = join_training(web_server.url, SLUG)
    page = new_tab(browser, "en")
    page.context.add_cookies(
        [{"name": f"coachable-{SLUG}", "value": token, "url": f"{web_server.url}/s/{SLUG}"}]
    )
    page.add_init_script(RECORD_PAINTS)
    page.add_init_script(slow_decodes(every=3, ms=SLOW_MS))
    page.goto(f"{web_server.url}/s/{SLUG}")
    episode = wait_for_episode(web_server.db, token)
    seen = page_record(page)
    page.context.close()

    seqs = {s["frame_seq"] for s in episode["steps"]}
    frames = [f for f in seen.frames if f["seq"] in seqs]
    assert len(frames) == episode["sent"] == len(episode["steps"]) > 100
    assert seen.decodes == len(seen.frames)  # one decode per frame, in arrival order
    # The late decodes did come after newer frames were painted (else the test shows nothing).
    slow = {f["seq"] for i, f in enumerate(seen.frames) if i % 3 == 1 and f["seq"] in seqs}
    assert episode["dropped"] >= len(slow) // 2 > 10

    painted = [seq for seq in seen.painted_seqs if seq in seqs]
    reported = [r["seq"] for r in seen.shown if r["seq"] in seqs]
    # Painted and reported in seq order only, every paint reported once, no late frame painted.
    assert strictly_increasing(painted), painted
    assert reported == painted
    assert len(slow & set(painted)) < len(slow) // 2
    # Paint times go forward with the frames.
    assert strictly_increasing([r["t"] for r in seen.shown if r["seq"] in seqs])
    # The server counted as shown exactly what the page reported, the rest as dropped.
    assert episode["shown"] == len(reported)
    assert episode["shown"] + episode["dropped"] == episode["sent"]
    # Each step's stored time on screen follows the step before.
    times = [s["t_shown"] for s in episode["steps"] if s["t_shown"] is not None]
    assert strictly_increasing(times)
    assert strictly_increasing([s["frame_seq"] for s in episode["steps"]])
