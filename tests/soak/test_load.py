"""The load benchmark's measurements: no lost rows at a few sessions, and the soak run."""

from __future__ import annotations

import importlib.util
import math
import os
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


def _load():
    sys.path.insert(0, str(BENCHMARKS))  # load.py imports serve.py beside it
    spec = importlib.util.spec_from_file_location("benchmark_load", BENCHMARKS / "load.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


load = _load()


def test_growth_is_the_slope_of_the_second_half():
    samples = [(t, 100.0) for t in range(0, 60, 10)] + [
        (t, 100.0 + (t - 60) / 60) for t in range(60, 130, 10)
    ]
    # first half flat (warm-up ignored), second half rising 1 MB per minute
    assert load.growth_mb_per_min(samples) == pytest.approx(1.0, abs=0.3)
    assert math.isnan(load.growth_mb_per_min([(0.0, 1.0)]))


def test_a_short_load_run_loses_no_row_and_acknowledges_every_event():
    r = load.measure("palette", 3, 2.0, 6.0)
    assert r.frames > 3 * 6 / 0.068 * 0.5  # the sessions ran (loosely: a loaded machine slips)
    assert r.events > 0 and math.isfinite(r.ack_p99)
    assert r.lost_events == 0
    assert r.lost_steps == 0


@pytest.mark.soak
def test_twenty_sessions_for_ten_minutes_hold_memory_and_lose_nothing():
    seconds = float(os.environ.get("COACHABLE_SOAK_SECONDS", 600))
    r = load.soak(20, seconds, sample_every=10.0)
    print(load.HEADER)
    print(load.row(r))
    growth = load.growth_mb_per_min(r.rss_samples)
    print(f"RSS {r.rss_samples[0][1]:.0f} -> {r.rss_samples[-1][1]:.0f} MB; {growth:+.2f} MB/min")
    assert r.lost_events == 0 and r.lost_steps == 0
    # 20 sessions keep everything they need in bounded buffers: no steady growth.
    assert growth < 1.0
