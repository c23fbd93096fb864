"""The statistics a claim about a simulation rests on, over experiment seeds and runs.

An experiment run over several experiment seeds gives, per algorithm, one number per seed (the
mean over that seed's runs): :func:`over_seeds` is their mean with a 95 % Student-t interval.
"A is better than B" compares the two algorithms run by run (the same seed and run meet the
same start states): :func:`paired` gives the mean difference, the wins and a two-sided
Wilcoxon signed-rank p. "Never" and "always" are counts (:func:`count`), with the exact
(Clopper-Pearson) 95 % interval of the rate they estimate.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

VERDICTS = ("reproduced", "weaker", "not reproduced")
"""How a thesis's statement fares: as stated, in the same direction but less (or not shown
significantly), or not at all."""

SIGNIFICANCE = 0.01
"""The level of the paired tests, the thesis's (5.3.1)."""


@dataclass(frozen=True)
class Estimate:
    """A mean over ``n`` seeds with its 95 % interval (NaN bounds with one seed)."""

    mean: float
    low: float
    high: float
    n: int

    def text(self, digits: int = 1, scale: float = 1.0, unit: str = "") -> str:
        """``"41.0 [40.2, 41.8]"``: the mean and the interval, times ``scale``."""
        fmt = f"{{:.{digits}f}}"

        def number(x: float) -> str:
            return fmt.format(x * scale).replace("-", "−") + unit

        if math.isnan(self.low):
            return number(self.mean)
        return f"{number(self.mean)} [{number(self.low)}, {number(self.high)}]"

    def contains(self, value: float) -> bool:
        """True when ``value`` lies in the interval."""
        return self.low <= value <= self.high


def over_seeds(values: Sequence[float], bounds: tuple[float, float] | None = None) -> Estimate:
    """Mean of the per-seed ``values`` with the 95 % t interval, clipped to ``bounds`` if given.

    ``bounds`` is the range the quantity can take (a rate: (0, 1)), so that an interval over
    three seeds does not reach rates below 0.
    """
    from scipy import stats

    n = len(values)
    if n == 0:
        raise ValueError("over_seeds: no values")
    mean = math.fsum(values) / n
    if n < 2:
        return Estimate(mean, math.nan, math.nan, n)
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    low, high = mean - half, mean + half
    if bounds is not None:
        low, high = max(low, bounds[0]), min(high, bounds[1])
    return Estimate(mean, low, high, n)


@dataclass(frozen=True)
class Comparison:
    """A paired comparison of A with B over runs: A minus B."""

    difference: float
    """The mean over pairs of A - B."""
    wins: int
    """Pairs where A is larger."""
    losses: int
    """Pairs where B is larger."""
    pairs: int
    p: float
    """Two-sided Wilcoxon signed-rank p (1.0 when every pair is equal)."""

    @property
    def significant(self) -> bool:
        """True when p is below :data:`SIGNIFICANCE`."""
        return self.p < SIGNIFICANCE

    def text(self, digits: int = 1) -> str:
        """``"+3.1, 40 of 60 runs, p = 0.002"``."""
        sign = "+" if self.difference >= 0 else "−"
        p = f"{self.p:.2g}" if self.p >= 1e-4 else "< 0.0001"
        eq = " = " if self.p >= 1e-4 else " "
        return (
            f"{sign}{abs(self.difference):.{digits}f}, higher in {self.wins} of {self.pairs} "
            f"runs, p{eq}{p}"
        )


def paired(a: Mapping[tuple[int, int], float], b: Mapping[tuple[int, int], float]) -> Comparison:
    """A against B over the (seed, run) pairs both have."""
    from scipy import stats

    keys = sorted(set(a) & set(b))
    if not keys:
        raise ValueError("paired: the two algorithms share no (seed, run)")
    diffs = [a[k] - b[k] for k in keys]
    wins = sum(1 for d in diffs if d > 0)
    losses = sum(1 for d in diffs if d < 0)
    # Every pair equal: no evidence either way (scipy would divide by zero).
    p = 1.0 if wins + losses == 0 else float(stats.wilcoxon(diffs).pvalue)
    return Comparison(math.fsum(diffs) / len(diffs), wins, losses, len(keys), p)


@dataclass(frozen=True)
class Count:
    """``k`` events in ``n`` trials, with the exact 95 % interval of the rate."""

    k: int
    n: int
    low: float
    high: float

    @property
    def rate(self) -> float:
        """k / n."""
        return self.k / self.n if self.n else math.nan

    def text(self, what: str = "episodes") -> str:
        """``"0 of 1500 episodes (≤ 0.25 %)"`` or ``"9 of 1500 episodes (0.6 %, 0.3–1.1 %)"``."""
        if self.k == 0:
            return f"0 of {self.n} {what} (rate ≤ {_percent(self.high)})"
        return (
            f"{self.k} of {self.n} {what} ({_percent(self.rate)}, "
            f"{_percent(self.low)}–{_percent(self.high)})"
        )


def _percent(x: float) -> str:
    digits = 1 if x >= 0.01 else 2
    return f"{100 * x:.{digits}f} %"


def count(events: Iterable[bool]) -> Count:
    """How many ``events`` are true, with the Clopper-Pearson 95 % interval of the rate."""
    from scipy import stats

    values = [bool(e) for e in events]
    k, n = sum(values), len(values)
    if n == 0:
        raise ValueError("count: no trials")
    low = 0.0 if k == 0 else float(stats.beta.ppf(0.025, k, n - k + 1))
    high = 1.0 if k == n else float(stats.beta.ppf(0.975, k + 1, n - k))
    return Count(k, n, low, high)
