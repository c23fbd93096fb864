"""Clock sync: offsets from minimum-RTT pings, drift, and the mapping onto the server's clock."""

from __future__ import annotations

import random

import pytest

from server.live.clock import ClockSync


def test_one_round_trip_gives_the_offset_at_its_midpoint():
    sync = ClockSync()
    sync.add(sent=10.0, browser=15.03, received=10.04)
    # midpoint 10.02, so the browser is 15.03 - 10.02 = 5.01 s ahead
    assert sync.offset() == pytest.approx(5.01)
    assert sync.to_server(15.03) == pytest.approx(10.02)
    assert sync.rtt_min == pytest.approx(0.04)


def test_the_minimum_rtt_sample_of_a_bucket_wins():
    sync = ClockSync(bucket=10.0)
    sync.add(10.0, 15.03, 10.04)  # rtt 40 ms, offset 5.010
    sync.add(10.5, 15.515, 10.52)  # rtt 20 ms, offset 15.515 - 10.51 = 5.005
    sync.add(11.0, 16.2, 11.3)  # rtt 300 ms (queued somewhere), offset 5.05: ignored
    assert sync.offset() == pytest.approx(5.005)
    assert sync.rtt_min == pytest.approx(0.02)


def test_a_drifting_browser_clock_is_tracked_by_a_line():
    sync = ClockSync(bucket=10.0, min_span=30.0)
    for t in (0.0, 10.0, 20.0, 30.0, 40.0):  # one sample per bucket, rtt 10 ms each
        sync.add(t - 0.005, t + 5.0 + 100e-6 * t, t + 0.005)
    assert sync.drift_ppm == pytest.approx(100.0)
    assert sync.offset(40.0) == pytest.approx(5.004)
    # Browser reading 5 s + 100 ppm ahead at server time 25 s maps back to 25 s.
    assert sync.to_server(25.0 + 5.0 + 100e-6 * 25.0) == pytest.approx(25.0)


def test_without_a_round_trip_there_is_no_offset():
    sync = ClockSync()
    with pytest.raises(RuntimeError):
        sync.to_server(1.0)
    with pytest.raises(ValueError):
        sync.add(sent=2.0, browser=1.0, received=1.0)


@pytest.mark.parametrize("seed", range(60))
def test_the_mapping_error_stays_within_the_jitter(seed):
    """Symmetric base delay, independent jitter each way: the error is at most the jitter.

    Clocks off by up to 10 s, drifting up to 200 ppm; delays of 1-200 ms, jitter up to 50 ms.
    """
    rng = random.Random(seed)
    offset, drift_ppm = rng.uniform(-10, 10), rng.uniform(-200, 200)
    delay, jitter = rng.uniform(0.001, 0.2), rng.uniform(0.0, 0.05)
    sync = ClockSync()
    start = 1000.0
    for i in range(90):  # one ping a second for a minute and a half
        sent = start + i
        up, down = delay + rng.uniform(0, jitter), delay + rng.uniform(0, jitter)
        at = sent + down
        sync.add(sent, at + offset + drift_ppm * 1e-6 * (at - start), at + up)
    for t in (start + 30.0, start + 60.0, start + 85.0):
        browser = t + offset + drift_ppm * 1e-6 * (t - start)
        assert abs(sync.to_server(browser) - t) <= jitter + 1e-6
