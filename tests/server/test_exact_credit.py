"""Credit that cancels the clock estimate's error, and presses on an episode's last step.

Simulated pages with the delays, jitter, skewed and drifting clocks a participant's browser
may have press feedback as the thesis's oracle does. The truth is on each page's own clock:
when it painted each step and when the key went down. The server maps a press and the paints
it credits with one offset, so its weights must be those the page's clock gives, to float
rounding, whatever its estimate of the offset.
"""

from __future__ import annotations

import os
import random

from server.live.sim_client import Network
from tests.server.conftest import add_study, fast_condition
from tests.server.test_latency import MAX_REACT, MIN_REACT, credit_on, timeline, trained
from tests.server.test_live import run_rows

NETWORKS = [
    Network(offset=5.0, delay=0.05, jitter=0.15),
    Network(offset=-5.0, delay=0.1, jitter=0.1, drift_ppm=200.0),
    Network(offset=10.0, delay=0.2, jitter=0.02, drift_ppm=-200.0),
    Network(offset=-10.0, delay=0.15, jitter=0.05, drift_ppm=120.0),
]
EXACT = 1e-6
SEED = int(os.environ.get("COACHABLE_TEST_SEED", random.randrange(2**31)))
"""The pages' seed (jitter, presses): fresh each run unless given, and printed."""


def tamer(name: str, **fields):
    return fast_condition(
        name=name,
        algorithm="tamer",
        interaction="feedback",
        hyperparameters={
            "f": {"alpha": 0.05},
            "credit": {"rule": "uniform", "min_react": MIN_REACT, "max_react": MAX_REACT},
        },
        **fields,
    )


def test_credit_equals_the_pages_own_clock_with_skew_drift_and_jitter(live_server):
    add_study(live_server.db, "exact", tamer("TAMER", step_wait_ms=68, episodes_per_run=1))
    pages, tokens = trained(live_server, "exact", NETWORKS, 0.5, seed=SEED)
    exact = total = 0
    worst = 0.0
    for page, token in zip(pages, tokens, strict=True):
        runs, episodes, _steps, events = run_rows(live_server.db, token)
        painted: dict[int, float] = {}
        for paint in sorted(page.paints.values(), key=lambda p: p.seq):
            painted.setdefault(paint.step, paint.t)
        presses = {p.id: p for p in page.presses}
        for event in events:
            if not event.accepted:
                continue
            press = presses[event.client_id]
            truth = credit_on(timeline(painted), press.t)
            server = {int(s): w for s, w in event.credited}
            gap = max(
                (abs(truth.get(k, 0.0) - server.get(k, 0.0)) for k in set(truth) | set(server)),
                default=0.0,
            )
            worst = max(worst, gap)
            total += 1
            ok = event.step == press.step and set(truth) == set(server) and gap <= EXACT
            exact += ok
            if not ok:  # what a failure shows
                print(f"\noff: event {event.client_id}: truth {truth}, server {server}")
            # The offset stored is the one the event's time was mapped with.
            assert event.t_browser - event.t_server == event.clock_offset
    print(
        f"\nseed {SEED}: feedback events: {total}; exact: {exact} ({exact / total:.2%}); "
        f"worst {worst:.2e}"
    )
    assert total >= 100
    assert exact >= 0.999 * total


def test_feedback_pressed_on_the_last_step_and_arriving_after_the_end_is_credited(live_server):
    # A press on every frame as it is painted, 0.2 s away from the server: each episode's last
    # frame is painted after its step executed, and its press arrives after the end.
    add_study(
        live_server.db,
        "late",
        tamer("TAMER", step_wait_ms=60, episodes_per_run=1),
    )
    delay = 0.2
    networks = [Network(offset=3.0, delay=delay, jitter=0.01)]
    (page,), (token,) = trained(live_server, "late", networks, 1.0, (0.0, 0.0), seed=SEED)
    runs, episodes, steps, events = run_rows(live_server.db, token)
    presses = {p.id: p for p in page.presses}
    late = 0
    for episode in episodes[runs[0].id]:
        last = max(s.index for s in steps[episode.id])
        end = max(s.t_executed for s in steps[episode.id])
        mine = [e for e in events if e.episode_id == episode.id]
        on_last = [e for e in mine if presses[e.client_id].step == last and e.t_received > end]
        # Pressed before the end's message (one delay on its way) could have reached the page.
        pressed_before = [e for e in on_last if presses[e.client_id].local < end + delay]
        assert pressed_before, "no press fell on the last step"
        for event in pressed_before:
            assert event.accepted, event.reason
            assert event.step == last and dict(map(tuple, event.credited))
            late += 1
        accepted = sum(1 for e in mine if e.accepted)
        assert episode.feedback == accepted  # the late ones are counted with the episode
    assert late >= 1
