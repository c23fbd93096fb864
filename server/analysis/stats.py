"""The statistics of the thesis's user studies (5.3), as small pure functions."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Band:
    """A mean per episode with a confidence band (None where one run cannot give a band)."""

    mean: list[float]
    low: list[float | None]
    high: list[float | None]
    n: list[int]


def confidence_band(rows: list[list[float]], level: float) -> Band:
    """Mean per column and its Student-t confidence interval at ``level`` (e.g. 0.8).

    Rows are runs, columns episodes; a shorter row simply has no value in later columns.
    """
    width = max((len(r) for r in rows), default=0)
    mean, low, high, n = [], [], [], []
    for j in range(width):
        column = np.array([r[j] for r in rows if len(r) > j], dtype=float)
        m = float(column.mean())
        if len(column) > 1:
            sem = float(column.std(ddof=1)) / math.sqrt(len(column))
            half = float(stats.t.ppf((1 + level) / 2, len(column) - 1)) * sem
        else:
            half = None
        mean.append(m)
        low.append(None if half is None else m - half)
        high.append(None if half is None else m + half)
        n.append(len(column))
    return Band(mean, low, high, n)


def fill_finished_early(returns: list[float], episodes: int, evaluation_mean: float) -> list[float]:
    """A run ended early, its missing episodes filled with its evaluation mean (thesis 5.3.2)."""
    return list(returns[:episodes]) + [evaluation_mean] * max(0, episodes - len(returns))


@dataclass(frozen=True)
class PairedTest:
    """A paired Wilcoxon signed-rank test on ``n`` pairs; p None when there is nothing to test."""

    n: int
    mean_x: float | None
    mean_y: float | None
    statistic: float | None
    p_value: float | None

    def significant(self, alpha: float) -> bool:
        """True when the null hypothesis of equal central tendency is rejected at ``alpha``."""
        return self.p_value is not None and self.p_value < alpha


def paired_wilcoxon(x: list[float], y: list[float]) -> PairedTest:
    """scipy's two-sided Wilcoxon signed-rank test of ``x`` against ``y`` (pairs in order)."""
    if len(x) != len(y):
        raise ValueError(f"paired samples need equal lengths, got {len(x)} and {len(y)}")
    n = len(x)
    mean_x = float(np.mean(x)) if n else None
    mean_y = float(np.mean(y)) if n else None
    if n == 0 or all(a == b for a, b in zip(x, y, strict=True)):
        return PairedTest(n, mean_x, mean_y, None, None)
    result = stats.wilcoxon(x, y)
    return PairedTest(n, mean_x, mean_y, float(result.statistic), float(result.pvalue))


def first_last_sums(per_episode: list[float], k: int = 2) -> tuple[float, float] | None:
    """Interactions of the first ``k`` and the last ``k`` episodes (thesis 5.3.2).

    None for runs shorter than ``2k`` episodes, where the two would overlap.
    """
    if len(per_episode) < 2 * k:
        return None
    return float(sum(per_episode[:k])), float(sum(per_episode[-k:]))
