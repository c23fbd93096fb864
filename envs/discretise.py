"""Continuous actions as a few discrete ones (thesis 6.2: "a well designed discretization").

A ``Box`` action space of d dimensions becomes a list of actions, each a point of the box. Each
dimension is cut into N values from its low to its high end (N = 3: low, centre, high). In
``product`` mode every combination of the dimensions' values is an action (N**d of them); in
``single`` mode one dimension at a time moves away from the centre while the others stay there,
plus the all-centre action (1 + d * (N - 1) actions, or d * N + 1 when N is even and the centre
is not among the values). Advice then chooses among these actions as among any discrete ones.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np
from gymnasium import spaces

DiscretiseMode = Literal["product", "single"]
MODES: tuple[DiscretiseMode, ...] = ("product", "single")
DEFAULT_BINS = 3


@dataclass(frozen=True)
class ActionGrid:
    """The discrete actions of a continuous action space and the point each one executes."""

    values: tuple[tuple[float, ...], ...]
    """The continuous action of each discrete action, one value per dimension."""
    dimensions: tuple[str, ...]
    """A name per dimension, used in the labels, e.g. ``("throttle",)``."""
    dtype: str = "float32"

    @property
    def n_actions(self) -> int:
        """How many discrete actions there are."""
        return len(self.values)

    def continuous(self, action: int) -> np.ndarray:
        """The point of the box that discrete ``action`` executes."""
        return np.asarray(self.values[int(action)], dtype=self.dtype)

    def label(self, action: int, lang: str = "en") -> str:
        """The values of ``action`` per dimension, e.g. ``"throttle −1.0, steer 0.0"``."""
        return ", ".join(
            f"{name} {_number(v, lang)}"
            for name, v in zip(self.dimensions, self.values[action], strict=True)
        )

    def name(self, action: int) -> str:
        """A stable identifier of ``action`` for data and protocol, e.g. ``"throttle-1"``."""
        return "_".join(
            f"{name}{v:+g}" for name, v in zip(self.dimensions, self.values[action], strict=True)
        )


def _number(value: float, lang: str) -> str:
    text = f"{value:+.1f}" if value != 0 else "0.0"
    text = text.replace("-", "\u2212")  # a true minus sign, as wide as the plus
    return text.replace(".", ",") if lang == "de" else text


def action_grid(
    space: spaces.Space,
    bins: int | list[int] = DEFAULT_BINS,
    mode: str = "product",
    dimensions: list[str] | None = None,
    field: str = "env_study.discretize",
) -> ActionGrid:
    """The discrete actions of the ``Box`` ``space``; ValueError names ``field`` when it cannot."""
    if not isinstance(space, spaces.Box):
        raise ValueError(
            f"{field}: only a continuous (Box) action space can be discretised; this env's "
            f"actions are {space}; remove discretize"
        )
    low = np.asarray(space.low, np.float64).reshape(-1)
    high = np.asarray(space.high, np.float64).reshape(-1)
    d = low.size
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError(f"{field}: the action space {space} is unbounded; it needs finite bounds")
    counts = [bins] * d if isinstance(bins, int) else list(bins)
    if len(counts) != d or any(isinstance(n, bool) or not isinstance(n, int) for n in counts):
        raise ValueError(
            f"{field}: expected an integer or a list of {d} integers (bins per dimension), "
            f"got {bins!r}"
        )
    if any(n < 2 for n in counts):
        raise ValueError(f"{field}: expected at least 2 values per dimension, got {bins!r}")
    if mode not in MODES:
        raise ValueError(
            f"env_study.discretize_mode: expected one of {', '.join(MODES)}, got {mode!r}"
        )
    names = list(dimensions) if dimensions is not None else _default_dimensions(d)
    if len(names) != d or len(set(names)) != d:
        raise ValueError(
            f"env_study.dimensions: expected {d} different names (one per action dimension), "
            f"got {dimensions!r}"
        )
    axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(low, high, counts, strict=True)]
    if mode == "product":
        points = [tuple(p) for p in itertools.product(*axes)]
    else:
        centre = (low + high) / 2
        points = [tuple(centre)]
        for dim, axis in enumerate(axes):
            for v in axis:
                if not np.isclose(v, centre[dim]):
                    point = centre.copy()
                    point[dim] = v
                    points.append(tuple(point))
    values = tuple(tuple(round(float(v), 6) for v in p) for p in points)
    return ActionGrid(values, tuple(names), str(space.dtype))


def _default_dimensions(d: int) -> list[str]:
    return ["action"] if d == 1 else [f"a{i + 1}" for i in range(d)]
