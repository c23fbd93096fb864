"""Feature representations of environment states (thesis 3, 5.2): one-hot, RBFs, tile coding,
hashed tile coding for many dimensions (``agents.hashed_tiles``), and frames for convolutional
networks (``agents.frame_features``).

Every class here implements ``agents.base.Features``: ``n_features`` and ``phi = features(state)``,
a 1-D float64 vector that encodes the state only; the models keep one row of weights per action
(appendix A). ``constant_sum`` is the sum of every feature vector when that sum does not depend on
the state (1 for one-hot, ``n_tilings`` for tile coding), else None; SARSA(lambda) uses it to start
Q at a chosen value.

``features_from_config`` builds them from plain dicts, e.g. the thesis's Mountain Car tile coding
``{"kind": "tiles", "tilings": 8, "tiles": [8, 8]}`` or the taxi's RBF position times one-hot
passenger flags ``{"kind": "product", "parts": [{"kind": "rbf", "centres": [5, 5], "dims": [0, 1]},
{"kind": "onehot", "dims": [2, 3, 4]}]}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from gymnasium import spaces


def _as_vector(state: Any) -> np.ndarray:
    return np.asarray(state, dtype=np.float64).reshape(-1)


def _box_bounds(low: Any, high: Any) -> tuple[np.ndarray, np.ndarray]:
    low = np.asarray(low, dtype=np.float64).reshape(-1)
    high = np.asarray(high, dtype=np.float64).reshape(-1)
    if low.shape != high.shape:
        raise ValueError(f"low has {low.size} dimensions but high has {high.size}")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError("the bounds must be finite; pass low/high for unbounded dimensions")
    if np.any(high <= low):
        raise ValueError(f"every high must exceed its low, got low={low}, high={high}")
    return low, high


class OneHot:
    """One indicator per discrete state: the flattened index of a Discrete/MultiDiscrete state."""

    def __init__(self, nvec: int | Sequence[int]) -> None:
        self.nvec = np.atleast_1d(np.asarray(nvec, dtype=np.int64))
        if np.any(self.nvec < 1):
            raise ValueError(f"every entry of nvec must be at least 1, got {self.nvec}")
        self.n_features = int(np.prod(self.nvec))
        # Row-major strides: the index of (s_0, s_1, ...) is sum_d s_d * prod(nvec[d+1:]).
        self._strides = np.concatenate([np.cumprod(self.nvec[::-1])[::-1][1:], [1]])
        self.constant_sum: float | None = 1.0

    def index(self, state: Any) -> int:
        """The flattened index of ``state`` (an int, or an int array shaped like ``nvec``)."""
        s = np.asarray(state, dtype=np.int64).reshape(-1)
        if s.size != self.nvec.size or np.any(s < 0) or np.any(s >= self.nvec):
            raise ValueError(f"state {state!r} is outside nvec {self.nvec.tolist()}")
        return int(s @ self._strides)

    def __call__(self, state: Any) -> np.ndarray:
        phi = np.zeros(self.n_features)
        phi[self.index(state)] = 1.0
        return phi


class RBFGrid:
    """Gaussian radial basis functions centred on a regular grid over the box [low, high].

    Centre ``c`` has value ``exp(-1/2 * sum_d ((s_d - c_d) / width_d) ** 2)``. The centres of
    dimension d are ``linspace(low_d, high_d, centres_per_dim[d])``; ``width`` defaults to the
    spacing between neighbouring centres, ``(high_d - low_d) / (centres_per_dim[d] - 1)``, so a
    state midway between two centres has value ``exp(-1/8)`` for both. With ``normalise`` the
    vector is divided by its sum (then ``constant_sum`` is 1).
    """

    def __init__(
        self,
        low: Any,
        high: Any,
        centres_per_dim: int | Sequence[int],
        width: float | Sequence[float] | None = None,
        normalise: bool = False,
    ) -> None:
        self.low, self.high = _box_bounds(low, high)
        counts = np.broadcast_to(np.asarray(centres_per_dim, dtype=np.int64), self.low.shape)
        if np.any(counts < 1):
            raise ValueError(f"every dimension needs at least one centre, got {counts}")
        self.centres_per_dim = counts.copy()
        self.centres = [
            np.linspace(lo, hi, int(n))
            for lo, hi, n in zip(self.low, self.high, counts, strict=True)
        ]
        # One centre in a dimension: it spans the box, as if its neighbours sat at the bounds.
        spacing = (self.high - self.low) / np.maximum(counts - 1, 1)
        if width is None:
            self.width = spacing
        else:
            self.width = np.broadcast_to(np.asarray(width, dtype=np.float64), self.low.shape).copy()
            if np.any(self.width <= 0):
                raise ValueError(f"width must be positive, got {width}")
        self.normalise = normalise
        self.n_features = int(np.prod(counts))
        self.constant_sum: float | None = 1.0 if normalise else None

    def __call__(self, state: Any) -> np.ndarray:
        s = _as_vector(state)
        # The Gaussian factorises over dimensions, so the grid is the outer product of 1-D RBFs.
        phi = np.ones(1)
        for d, centres in enumerate(self.centres):
            z = (s[d] - centres) / self.width[d]
            phi = np.multiply.outer(phi, np.exp(-0.5 * z * z)).reshape(-1)
        if self.normalise:
            phi /= phi.sum()
        return phi


class TileCoding:
    """Tile coding with ``n_tilings`` displaced grids (Sutton & Barto 2018, 9.5.4).

    Each tiling cuts dimension d into tiles of width ``w_d = (high_d - low_d) / tiles_per_dim[d]``
    and is displaced by a fraction of a tile: with ``offsets="asymmetric"`` tiling j is moved by
    ``j * (1, 3, 5, ...) / n_tilings`` tile widths (modulo one tile), the displacement vector S&B
    recommend; ``"uniform"`` moves every dimension by ``j / n_tilings``. Displaced tilings need one
    extra tile per dimension to cover the box, so each tiling has ``prod(tiles_per_dim + 1)``
    tiles and the vector has ``n_tilings * prod(tiles_per_dim + 1)`` entries, exactly
    ``n_tilings`` of them 1. States outside the box fall into the border tiles.
    """

    def __init__(
        self,
        low: Any,
        high: Any,
        n_tilings: int,
        tiles_per_dim: int | Sequence[int],
        offsets: Literal["asymmetric", "uniform"] = "asymmetric",
    ) -> None:
        self.low, self.high = _box_bounds(low, high)
        if n_tilings < 1:
            raise ValueError(f"n_tilings must be at least 1, got {n_tilings}")
        tiles = np.broadcast_to(np.asarray(tiles_per_dim, dtype=np.int64), self.low.shape).copy()
        if np.any(tiles < 1):
            raise ValueError(f"tiles_per_dim must be at least 1, got {tiles}")
        if offsets == "asymmetric":
            displacement = 2 * np.arange(self.low.size) + 1
        elif offsets == "uniform":
            displacement = np.ones(self.low.size, dtype=np.int64)
        else:
            raise ValueError(f"offsets must be 'asymmetric' or 'uniform', got {offsets!r}")
        self.n_tilings = int(n_tilings)
        self.tiles_per_dim = tiles
        self.tile_width = (self.high - self.low) / tiles
        j = np.arange(self.n_tilings)[:, None]
        self.offsets = (j * displacement[None, :] % self.n_tilings) / self.n_tilings
        """Displacement of each tiling (rows) per dimension (columns), in tile widths."""
        side = tiles + 1
        self.tiles_per_tiling = int(np.prod(side))
        self.n_features = self.n_tilings * self.tiles_per_tiling
        self._side_max = tiles.astype(np.float64)  # the highest tile index per dimension
        self._per_width = 1.0 / self.tile_width
        self._strides = np.concatenate([np.cumprod(side[::-1])[::-1][1:], [1]])
        self._tiling_base = np.arange(self.n_tilings) * self.tiles_per_tiling
        self.constant_sum: float | None = float(self.n_tilings)

    def active(self, state: Any) -> np.ndarray:
        """The indices of the ``n_tilings`` active tiles, one per tiling, in tiling order."""
        # Clamping the state to the box before displacing it gives the same tiles as clamping
        # the tile coordinates afterwards, and the coordinates are then non-negative, so
        # truncation is floor.
        scaled = (np.asarray(state, dtype=np.float64).reshape(-1) - self.low) * self._per_width
        scaled = np.minimum(np.maximum(scaled, 0.0), self._side_max)
        coords = (scaled + self.offsets).astype(np.int64)
        return coords.dot(self._strides) + self._tiling_base

    def __call__(self, state: Any) -> np.ndarray:
        phi = np.zeros(self.n_features)
        phi[self.active(state)] = 1.0
        return phi


class Identity:
    """The raw state as a float vector, for networks that learn their own features."""

    def __init__(self, n_features: int) -> None:
        self.n_features = int(n_features)
        self.constant_sum: float | None = None

    def __call__(self, state: Any) -> np.ndarray:
        return _as_vector(state).copy()


class Normalised:
    """The state scaled affinely from the box [low, high] to [-1, 1], for networks."""

    def __init__(self, low: Any, high: Any) -> None:
        self.low, self.high = _box_bounds(low, high)
        self.n_features = self.low.size
        self._centre = (self.high + self.low) / 2
        self._half = (self.high - self.low) / 2
        self.constant_sum: float | None = None

    def __call__(self, state: Any) -> np.ndarray:
        return (_as_vector(state) - self._centre) / self._half


class Select:
    """Applies ``inner`` to the state dimensions ``dims`` only."""

    def __init__(self, dims: Sequence[int], inner: Any) -> None:
        self.dims = np.asarray(dims, dtype=np.int64)
        self.inner = inner
        self.n_features = inner.n_features
        self.constant_sum: float | None = getattr(inner, "constant_sum", None)

    def __call__(self, state: Any) -> np.ndarray:
        return self.inner(np.asarray(state).reshape(-1)[self.dims])


class Product:
    """The tensor product of two feature vectors: each feature of ``a`` times each of ``b``."""

    def __init__(self, a: Any, b: Any) -> None:
        self.a, self.b = a, b
        self.n_features = a.n_features * b.n_features
        sa, sb = getattr(a, "constant_sum", None), getattr(b, "constant_sum", None)
        self.constant_sum: float | None = sa * sb if sa is not None and sb is not None else None

    def __call__(self, state: Any) -> np.ndarray:
        return np.multiply.outer(self.a(state), self.b(state)).reshape(-1)


class Concat:
    """Several feature vectors side by side."""

    def __init__(self, *parts: Any) -> None:
        if not parts:
            raise ValueError("Concat needs at least one part")
        self.parts = parts
        self.n_features = sum(p.n_features for p in parts)
        sums = [getattr(p, "constant_sum", None) for p in parts]
        self.constant_sum: float | None = None if None in sums else float(sum(sums))

    def __call__(self, state: Any) -> np.ndarray:
        return np.concatenate([p(state) for p in self.parts])


_KEYS: dict[str, set[str]] = {
    "onehot": {"dims"},
    "rbf": {"centres", "width", "normalise", "dims", "low", "high"},
    "tiles": {"tilings", "tiles", "offsets", "dims", "low", "high"},
    "hashed": {"tilings", "tiles", "size", "offsets", "dims", "low", "high"},
    "image": {"size", "grey"},
    "identity": {"dims"},
    "normalised": {"dims", "low", "high"},
    "product": {"parts"},
    "concat": {"parts"},
}
_REQUIRED: dict[str, set[str]] = {"tiles": {"tilings", "tiles"}, "hashed": {"tilings", "tiles"}}


def _space_bounds(space: spaces.Space) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(space, spaces.Discrete):
        return np.array([space.start], float), np.array([space.start + space.n - 1], float)
    if isinstance(space, spaces.MultiDiscrete):
        nvec = np.asarray(space.nvec).reshape(-1)
        return np.zeros(nvec.size), (nvec - 1).astype(np.float64)
    if isinstance(space, spaces.Box):
        return (
            np.asarray(space.low, np.float64).reshape(-1),
            np.asarray(space.high, np.float64).reshape(-1),
        )
    raise ValueError(f"features need a Discrete, MultiDiscrete or Box space, got {space}")


def _check_keys(cfg: dict) -> str:
    if not isinstance(cfg, dict) or "kind" not in cfg:
        raise ValueError(f"a feature config is a dict with a 'kind', got {cfg!r}")
    kind = cfg["kind"]
    if kind not in _KEYS:
        raise ValueError(f"unknown feature kind {kind!r}; allowed kinds: {', '.join(_KEYS)}")
    allowed = _KEYS[kind] | {"kind"}
    for key in cfg:
        if key not in allowed:
            raise ValueError(
                f"unknown key {key!r} for feature kind {kind!r}; allowed keys: "
                f"{', '.join(sorted(allowed))}"
            )
    missing = _REQUIRED.get(kind, set()) - set(cfg)
    if missing:
        raise ValueError(f"feature kind {kind!r} needs the keys: {', '.join(sorted(missing))}")
    return kind


def features_from_config(cfg: dict, observation_space: spaces.Space) -> Any:
    """Builds the features a plain dict describes, with bounds from ``observation_space``.

    Kinds and their keys: ``onehot``; ``rbf`` (``centres`` per dimension, by default one per
    value of a discrete space; ``width``; ``normalise``); ``tiles``
    (``tilings``, ``tiles``, ``offsets``); ``hashed`` (tiles hashed into ``size`` features, for
    six or more dimensions); ``image`` (``size`` [height, width], ``grey``: a frame for a
    convolutional network); ``identity``; ``normalised``; ``product`` and
    ``concat`` (``parts``: a list of configs; a product of more than two parts nests left to
    right). Every non-composite kind takes ``dims`` (the state dimensions it sees) and the
    box kinds take ``low``/``high`` to override the space's bounds (needed for unbounded Boxes).
    MultiDiscrete bounds are 0 and nvec - 1. Unknown kinds or keys raise ValueError.
    """
    kind = _check_keys(cfg)
    if kind in ("product", "concat"):
        parts = cfg.get("parts")
        if not isinstance(parts, list) or not parts:
            raise ValueError(f"feature kind {kind!r} needs 'parts', a non-empty list of configs")
        built = [features_from_config(p, observation_space) for p in parts]
        if kind == "concat":
            return Concat(*built)
        result = built[0]
        for part in built[1:]:
            result = Product(result, part)
        return result
    if kind == "image":
        from agents.frame_features import ImageFeatures

        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) not in (
            2,
            3,
        ):
            raise ValueError(
                f"feature kind 'image' needs a picture (a Box of shape H×W or H×W×C), got "
                f"{observation_space}"
            )
        return ImageFeatures(cfg.get("size", (84, 84)), cfg.get("grey", True))

    low, high = _space_bounds(observation_space)
    dims = cfg.get("dims")
    if dims is not None:
        dims = [int(d) for d in dims]
        if any(d < 0 or d >= low.size for d in dims):
            raise ValueError(f"dims {dims} outside the state's {low.size} dimensions")
        low, high = low[dims], high[dims]
    low = np.asarray(cfg.get("low", low), np.float64).reshape(-1)
    high = np.asarray(cfg.get("high", high), np.float64).reshape(-1)

    if kind == "onehot":
        if not isinstance(observation_space, spaces.Discrete | spaces.MultiDiscrete):
            raise ValueError("feature kind 'onehot' needs a Discrete or MultiDiscrete space")
        start = getattr(observation_space, "start", 0)
        if np.any(np.asarray(start) != 0):
            raise ValueError("feature kind 'onehot' needs a space that starts at 0")
        inner: Any = OneHot((high - low + 1).astype(np.int64))
    elif kind == "rbf":
        if "centres" in cfg:
            centres = cfg["centres"]
        elif isinstance(observation_space, spaces.Box):
            raise ValueError("feature kind 'rbf' on a Box space needs the key 'centres'")
        else:
            centres = (high - low + 1).astype(np.int64)  # one centre per discrete value
        inner = RBFGrid(
            low, high, centres, width=cfg.get("width"), normalise=cfg.get("normalise", False)
        )
    elif kind == "tiles":
        inner = TileCoding(
            low, high, cfg["tilings"], cfg["tiles"], offsets=cfg.get("offsets", "asymmetric")
        )
    elif kind == "hashed":
        from agents.hashed_tiles import HashedTiles

        inner = HashedTiles(
            low,
            high,
            cfg["tilings"],
            cfg["tiles"],
            size=cfg.get("size", 4096),
            offsets=cfg.get("offsets", "asymmetric"),
        )
    elif kind == "identity":
        inner = Identity(low.size)
    else:
        inner = Normalised(low, high)
    return inner if dims is None else Select(dims, inner)
