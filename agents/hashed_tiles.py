"""Hashed tile coding for observations of many dimensions (tiles3, Sutton & Barto 2018, 9.5.4)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np

from agents.features import TileCoding


def _splitmix64(n: int, seed: int = 0x7115) -> np.ndarray:
    """``n`` numbers of SplitMix64 from ``seed``, cut to 62 bits: a fixed sequence written out
    here, so no library's random stream (which may change between versions) decides it."""
    mask, x, out = (1 << 64) - 1, seed, []
    for _ in range(n):
        x = (x + 0x9E3779B97F4A7C15) & mask
        z = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        out.append((z ^ (z >> 31)) >> 2)
    return np.array(out, dtype=np.int64)


_HASH_MULTIPLIERS = _splitmix64(4097)
"""Fixed multipliers of the tile hash, one per dimension and one for the tiling: the same tile
gets the same index in every process, on every machine and with every numpy."""


class HashedTiles:
    """Tile coding whose tiles are hashed into ``size`` features (tiles3, Sutton & Barto 9.5.4).

    The tilings are those of :class:`TileCoding`, but a tile's index is a hash of its tiling and
    its coordinates modulo ``size``, so the vector stays ``size`` long however many dimensions
    the state has (Acrobot's six do not mean 9**6 tiles per tiling). Distant tiles may share a
    feature; with ``size`` well above the tiles a task visits that rarely matters. Exactly
    ``n_tilings`` entries are added per state (a collision between two of its own tiles gives an
    entry of 2), so ``constant_sum`` is ``n_tilings``.
    """

    def __init__(
        self,
        low: Any,
        high: Any,
        n_tilings: int,
        tiles_per_dim: int | Sequence[int],
        size: int = 4096,
        offsets: Literal["asymmetric", "uniform"] = "asymmetric",
    ) -> None:
        self.grid = TileCoding(low, high, n_tilings, tiles_per_dim, offsets)
        if size < 1:
            raise ValueError(f"size must be at least 1, got {size}")
        d = self.grid.low.size
        if d + 1 > _HASH_MULTIPLIERS.size:
            raise ValueError(f"hashed tiles take at most {_HASH_MULTIPLIERS.size - 1} dimensions")
        self.n_tilings = self.grid.n_tilings
        self.size = int(size)
        self.n_features = self.size
        self._mult = _HASH_MULTIPLIERS[:d] | 1
        self._tiling_salt = np.arange(self.n_tilings, dtype=np.int64) * _HASH_MULTIPLIERS[d]
        self.constant_sum: float | None = float(self.n_tilings)

    def active(self, state: Any) -> np.ndarray:
        """The hashed index of each tiling's active tile, in tiling order."""
        g = self.grid
        scaled = (np.asarray(state, dtype=np.float64).reshape(-1) - g.low) * g._per_width
        scaled = np.minimum(np.maximum(scaled, 0.0), g._side_max)
        coords = (scaled + g.offsets).astype(np.int64)
        with np.errstate(over="ignore"):
            h = (coords * self._mult).sum(axis=1) + self._tiling_salt
            h ^= h >> 31  # mix the high bits into the low ones the modulo keeps
            h *= np.int64(0x5BD1E995)
            h ^= h >> 29
        return np.mod(h, self.size)

    def __call__(self, state: Any) -> np.ndarray:
        phi = np.zeros(self.n_features)
        np.add.at(phi, self.active(state), 1.0)
        return phi
