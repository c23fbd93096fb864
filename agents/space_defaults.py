"""Defaults for an env Coachable does not know, chosen from its observation space.

The thesis tuned its four environments by hand (``agents/defaults.py``). Any other env gets
features from what its observations are, and learner settings scaled to those features:

- ``Discrete`` → one-hot; ``MultiDiscrete`` → one-hot of the combination (hashed tiles when
  there are more than 100 000 combinations);
- a ``Box`` of up to five dimensions → tile coding, 8 tilings over its ranges (the space's
  bounds; ``env_study.observation_low/high``; or a short random rollout for unbounded ones),
  as many tiles per dimension as keep a tiling near 4096 tiles (at most 8);
- six or more dimensions → hashed tile coding (Sutton's tiles3), 8 tilings of 4 tiles per
  dimension hashed into 8192 features; integer-valued observations (MiniGrid's view) get one
  tiling with a tile per value, so each observation is its own feature: a hashed table;
- frames (``envs.observation.is_image_space``) → only the deep learners, through a small
  convolutional network (``agents.networks.ConvNet``) on 64×64 grey frames. The linear
  learners refuse them.

The deep learners take the ranges' normalised observation (or the frame). Step sizes are
divided by the features' constant sum (the active tiles), so one update moves a value by the
same amount whatever the tiling. ``describe`` says which choice was made and why.
"""

from __future__ import annotations

import copy
import functools
import json
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:
    from envs.spec import EnvSpec

TILINGS = 8
TILES_PER_TILING = 1024
MAX_TILES = 8
DENSE_DIMS = 5
"""Up to this many dimensions tile coding is dense; beyond it the tiles are hashed."""
HASHED_SIZE = 8192
HASHED_TILES = 4
TABLE_SIZE = 1 << 16
ONEHOT_LIMIT = 100_000
FRAME = [64, 64]
"""Height and width of the frames the convolutional network sees (Mnih et al.: 84×84)."""

GREEDY = {"start": 0.0, "end": 0.0, "decay_episodes": None}
EXPLORING = {"start": 0.1, "end": 0.0, "decay_episodes": None}


class FeatureError(ValueError):
    """An observation the chosen learner cannot featurise."""


def _observation_space(spec: EnvSpec) -> spaces.Space:
    env = spec.make(render_mode=None)
    try:
        return env.observation_space
    finally:
        env.close()


def linear_features(spec: EnvSpec) -> tuple[dict[str, Any], str]:
    """The linear learners' features for ``spec`` and why they were chosen."""
    from envs.observation import is_image_space, observation_ranges

    if spec.study.features is not None:
        return copy.deepcopy(spec.study.features), "env_study.features"
    space = _observation_space(spec)
    if isinstance(space, spaces.Discrete):
        return {"kind": "onehot"}, f"one-hot of the {space.n} discrete states"
    if isinstance(space, spaces.MultiDiscrete):
        n = int(np.prod(space.nvec))
        if n <= ONEHOT_LIMIT:
            return {"kind": "onehot"}, f"one-hot of the {n} combinations"
        tiles = [int(v) for v in np.asarray(space.nvec).reshape(-1)]
        return {"kind": "hashed", "tilings": 1, "tiles": tiles, "size": TABLE_SIZE}, (
            f"{n} combinations: a hashed table of {TABLE_SIZE} features"
        )
    if is_image_space(space):
        raise FeatureError(
            f"env: {spec.env}'s observations are frames {space.shape}; the linear learners "
            "(sarsa, tamer, advice, ...) cannot featurise them. Choose a deep learner "
            "(dqn, deep_tamer, deep_advice), or give env_study.features"
        )
    if not isinstance(space, spaces.Box):
        raise FeatureError(f"env: no features for the observation space {space}")
    low, high = observation_ranges(spec)
    d = low.size
    ranges = {"low": low.tolist(), "high": high.tolist()}
    if np.issubdtype(space.dtype, np.integer) and d > DENSE_DIMS:
        tiles = [int(v) for v in (high - low + 1)]
        cfg = {"kind": "hashed", "tilings": 1, "tiles": tiles, "size": TABLE_SIZE, **ranges}
        return cfg, f"{d} integer dimensions: a hashed table of {TABLE_SIZE} features"
    if d > DENSE_DIMS:
        cfg = {
            "kind": "hashed",
            "tilings": TILINGS,
            "tiles": HASHED_TILES,
            "size": HASHED_SIZE,
            **ranges,
        }
        return cfg, (
            f"{d} dimensions: hashed tile coding, {TILINGS} tilings of {HASHED_TILES} tiles per "
            f"dimension in {HASHED_SIZE} features"
        )
    tiles = int(min(MAX_TILES, max(2, np.floor(TILES_PER_TILING ** (1 / d)) - 1)))
    cfg = {"kind": "tiles", "tilings": TILINGS, "tiles": tiles, **ranges}
    return cfg, f"{d} dimensions: tile coding, {TILINGS} tilings of {tiles} tiles per dimension"


def deep_features(spec: EnvSpec) -> tuple[dict[str, Any], dict[str, Any], str]:
    """The deep learners' features, extra learner settings and why they were chosen."""
    from envs.observation import is_image_space, observation_ranges

    space = _observation_space(spec)
    if spec.study.deep_features is not None:
        cfg = copy.deepcopy(spec.study.deep_features)
        return cfg, _image_settings(cfg), "env_study.deep_features"
    if is_image_space(space):
        cfg = {"kind": "image", "size": list(FRAME), "grey": True}
        return (
            cfg,
            _image_settings(cfg),
            (
                f"frames {space.shape}: {FRAME[0]}×{FRAME[1]} grey into a convolutional network "
                "(Mnih et al. 2015)"
            ),
        )
    if isinstance(space, spaces.Discrete | spaces.MultiDiscrete):
        return {"kind": "onehot"}, {}, "one-hot of the discrete states into an MLP"
    if not isinstance(space, spaces.Box):
        raise FeatureError(f"env: no features for the observation space {space}")
    low, high = observation_ranges(spec)
    cfg = {"kind": "normalised", "low": low.tolist(), "high": high.tolist()}
    return cfg, {}, f"{low.size} dimensions scaled to [-1, 1] into an MLP (150, 120)"


def _image_settings(cfg: dict[str, Any]) -> dict[str, Any]:
    if cfg.get("kind") != "image":
        return {}
    height, width = cfg.get("size", FRAME)
    channels = 1 if cfg.get("grey", True) else 3
    return {"image_shape": [channels, height, width], "hidden": [256], "memory_size": 5000}


def credit_steps(step_wait_ms: int) -> int:
    """Steps a feedback is spread over: about a fifth of a second of steps, 1 to 10."""
    return int(np.clip(round(200 / step_wait_ms), 1, 10))


DEEP_KINDS = ("dqn", "deep_tamer", "deep_advice")
"""Learner kinds with a network: they take the deep features."""


def space_env_defaults(spec: EnvSpec) -> dict[str, Any]:
    """Channels, credit and policy for ``spec`` in the shape of ``agents.defaults``, plus the
    ``linear`` and ``deep`` features that :func:`learner_defaults` hands a learner kind the
    channel's default does not have."""
    return copy.deepcopy(_space_env_defaults(spec.key, spec))


@functools.lru_cache(maxsize=64)
def _cached(key: str) -> dict[str, Any]:
    from envs.spec import EnvSpec

    data = json.loads(key)
    return _build(EnvSpec(data["env"], data["env_kwargs"], data["env_study"]))


def _space_env_defaults(key: str, spec: EnvSpec) -> dict[str, Any]:
    return _cached(key)


def _build(spec: EnvSpec) -> dict[str, Any]:
    try:
        linear, linear_why = linear_features(spec)
        linear_error = None
    except FeatureError as err:
        linear, linear_why, linear_error = None, "", str(err)
    deep, extra, deep_why = deep_features(spec)
    base: dict[str, Any] = {
        "linear": linear,
        "linear_error": linear_error,
        "deep": {"features": deep, **extra},
        "why": {"linear": linear_why or linear_error, "deep": deep_why},
    }
    if linear is not None:
        total = _constant_sum(linear)
        channels = {
            "q": {
                "kind": "sarsa",
                "features": linear,
                "alpha": 0.1 / total,
                "gamma": 0.99,
                "lam": 0.9,
            },
            "f": {"kind": "tamer", "features": linear, "alpha": 0.2 / total},
            "a": {"kind": "advice", "features": linear, "alpha": 0.2 / total},
            "a_s": {"kind": "srl_table", "features": linear},
        }
    else:
        channels = {
            "q": {"kind": "dqn", **base["deep"], "lr": 1e-4, "gamma": 0.99},
            "f": {"kind": "deep_tamer", **base["deep"], "lr": 1e-4},
            "a": {"kind": "deep_advice", **base["deep"], "lr": 1e-4},
            "a_s": {"kind": "srl_table", "features": deep},
        }
    k = credit_steps(spec.study.step_wait_ms)
    base["channels"] = channels
    base["credit"] = {"rule": "last_k", "k": k, "min_react": 0.2, "max_react": 0.9}
    base["policy"] = dict(GREEDY)
    return base


def learner_defaults(base: dict[str, Any], channel: str, kind: str) -> dict[str, Any]:
    """The settings of learner ``kind`` in ``channel`` when it is not the channel's default:
    deep kinds get the deep features, the others the linear ones (FeatureError when the
    observation has none, e.g. frames)."""
    if kind in DEEP_KINDS:
        return {"kind": kind, **copy.deepcopy(base["deep"])}
    if kind == "srl_table":
        return {"kind": kind, "features": copy.deepcopy(base["channels"][channel]["features"])}
    if base["linear"] is None:
        raise FeatureError(f"{channel} ({kind}): {base['linear_error']}")
    return {"kind": kind, "features": copy.deepcopy(base["linear"])}


def space_algorithm_defaults(env: str, algorithm: str) -> dict[str, Any]:
    """Settings of ``algorithm`` over the space's defaults: a little exploration for the ones
    that learn from reward alone (an unknown env's values start at 0, not at an optimistic
    guess as the thesis set for Mountain Car)."""
    if algorithm in ("sarsa", "dqn"):
        return {"policy": copy.deepcopy(EXPLORING)}
    return {}


def _constant_sum(cfg: dict[str, Any]) -> float:
    if cfg.get("kind") in ("tiles", "hashed"):
        return float(cfg["tilings"])
    return 1.0
