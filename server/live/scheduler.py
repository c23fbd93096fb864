"""The step deadlines of an episode: an absolute schedule, so the pace never drifts.

Step k is due at ``start + k * step_wait``, whatever the previous steps cost: a late step does
not push the later ones back. Only a delay longer than a whole step (a pause, a reconnect)
re-anchors the schedule, which is counted, so the data say when the pace was not kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DeadlineSchedule:
    """Deadlines ``anchor + (k - k0) * step_wait`` and the lateness of every step."""

    step_wait: float
    anchor: float
    first: int = 0
    """The step index the anchor belongs to."""
    lateness: list[float] = field(default_factory=list)
    """Seconds each frame went out after its deadline."""
    reanchors: int = 0

    def due(self, k: int) -> float:
        """When step ``k``'s frame is due on screen."""
        return self.anchor + (k - self.first) * self.step_wait

    def reanchor(self, k: int, t: float) -> None:
        """Step ``k`` is due at ``t`` from now on (after a pause or an overrun)."""
        self.anchor, self.first = t, k
        self.reanchors += 1

    def sent(self, k: int, t: float) -> float:
        """Step ``k``'s frame went out at ``t``; returns its lateness, re-anchoring on overruns."""
        late = t - self.due(k)
        self.lateness.append(late)
        if late > self.step_wait:
            self.reanchor(k, t)
        return late


def lateness_summary(lateness: list[float]) -> dict[str, float]:
    """p50, p99 and max of step lateness in milliseconds (NaN without steps)."""
    if not lateness:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    ms = np.asarray(lateness) * 1000.0
    return {
        "p50": float(np.percentile(ms, 50)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(ms.max()),
    }
