"""Clocks: the server's timeline, and each browser's clock mapped onto it (latency correction).

The server stamps everything with ``ServerClock.now()``: Unix seconds taken once at start and
advanced by the monotonic clock, so it never jumps and stays comparable with wall-clock dates.

``ClockSync`` estimates a browser's clock offset from ping/pong round trips, as NTP does: a ping
leaves at server time s0, the browser answers with its clock b, the pong arrives at s1. If both
directions take equally long, the browser's clock read b at server time (s0 + s1) / 2, so the
offset is ``theta = b - (s0 + s1) / 2`` and its error is at most ``(s1 - s0) / 2``. Round trips
that queued somewhere are longer and less certain, so only the minimum-RTT samples count: the
best sample of every ``bucket`` seconds. Across buckets a straight line ``theta(t) = a + r t``
tracks a drifting browser clock (r is its rate error, parts per million).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np


class ServerClock:
    """Unix seconds advanced by the monotonic clock: never jumps backwards during a run."""

    def __init__(self) -> None:
        self._epoch = time.time()
        self._mono = time.monotonic()

    def now(self) -> float:
        """The current server time, seconds."""
        return self._epoch + (time.monotonic() - self._mono)


@dataclass(frozen=True)
class SyncSample:
    """One ping/pong: when it left and came back (server seconds), and the browser's reading."""

    sent: float
    browser: float
    received: float

    @property
    def rtt(self) -> float:
        """The round-trip time, seconds."""
        return self.received - self.sent

    @property
    def midpoint(self) -> float:
        """The server time the browser most likely read its clock."""
        return 0.5 * (self.sent + self.received)

    @property
    def offset(self) -> float:
        """Browser minus server clock, if both directions took equally long."""
        return self.browser - self.midpoint


class ClockSync:
    """The offset of one browser's clock from the server's, from minimum-RTT ping samples."""

    def __init__(self, bucket: float = 10.0, buckets: int = 12, min_span: float = 30.0) -> None:
        self.bucket = bucket
        """Seconds per bucket; the minimum-RTT sample of each bucket is kept."""
        self.buckets = buckets
        """Buckets the drift line is fitted over (the last ``bucket * buckets`` seconds)."""
        self.min_span = min_span
        """Seconds of buckets needed before a drift is fitted (less: a constant offset)."""
        self._best: deque[SyncSample] = deque(maxlen=buckets)
        self.samples = 0
        self.rtt_min: float | None = None
        self._line: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def synced(self) -> bool:
        """True once at least one round trip was measured."""
        return self.samples > 0

    @property
    def recent_rtt(self) -> float | None:
        """The best round trip (s) of the newest bucket, the latest estimate; None: none yet."""
        return self._best[-1].rtt if self._best else None

    def add(self, sent: float, browser: float, received: float) -> None:
        """Record a ping sent at ``sent``, answered with ``browser``, back at ``received``."""
        sample = SyncSample(sent, browser, received)
        if sample.rtt < 0:
            raise ValueError(f"a pong cannot arrive before its ping (rtt {sample.rtt:.6f} s)")
        self.samples += 1
        self.rtt_min = sample.rtt if self.rtt_min is None else min(self.rtt_min, sample.rtt)
        key = int(sample.midpoint // self.bucket)
        if self._best and int(self._best[-1].midpoint // self.bucket) == key:
            if sample.rtt < self._best[-1].rtt:
                self._best[-1] = sample
        else:
            self._best.append(sample)
        self._line = self._fit()

    def _fit(self) -> tuple[float, float, float]:
        """(reference time, offset there, rate): a line through the buckets' best samples."""
        best = list(self._best)
        newest = best[-1]
        span = newest.midpoint - best[0].midpoint
        if len(best) < 3 or span < self.min_span:
            # Too short to see a drift: the single best round trip is the estimate.
            winner = min(best, key=lambda s: s.rtt)
            return winner.midpoint, winner.offset, 0.0
        t = np.array([s.midpoint for s in best])
        y = np.array([s.offset for s in best])
        # Weight each bucket by how certain its sample is: error bound rtt / 2.
        w = 1.0 / np.maximum(np.array([s.rtt for s in best]), 1e-4) ** 2
        t_ref = float(np.average(t, weights=w))
        y_ref = float(np.average(y, weights=w))
        rate = float(np.sum(w * (t - t_ref) * (y - y_ref)) / np.sum(w * (t - t_ref) ** 2))
        return t_ref, y_ref, rate

    def offset(self, at: float | None = None) -> float:
        """Browser minus server clock at server time ``at`` (default: the latest sample)."""
        if not self.synced:
            raise RuntimeError("no clock-sync round trip yet")
        t_ref, y_ref, rate = self._line
        if at is None:
            at = self._best[-1].midpoint
        return y_ref + rate * (at - t_ref)

    @property
    def drift_ppm(self) -> float:
        """How fast the browser's clock gains on the server's, parts per million."""
        return self._line[2] * 1e6

    def to_server(self, browser: float) -> float:
        """The server time at which the browser's clock read ``browser`` (seconds both)."""
        if not self.synced:
            raise RuntimeError("no clock-sync round trip yet")
        t_ref, y_ref, rate = self._line
        # Solve s = browser - (y_ref + rate (s - t_ref)) for s.
        return (browser - y_ref + rate * t_ref) / (1.0 + rate)
