"""Observations as the learners take them: flat, with known ranges, images kept whole.

``Discrete``, ``MultiDiscrete`` and ``Box`` observations pass unchanged. ``Dict`` and ``Tuple``
observations are flattened with gymnasium's ``flatten_space``/``flatten`` (discrete parts become
one-hot), after dropping the parts no learner can use (text such as MiniGrid's mission).
``observation_ranges`` gives each dimension of a ``Box`` a finite range: the file's, else the
space's, else for an unbounded dimension the range a short seeded random rollout visits,
widened by a quarter on each side.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:
    from envs.spec import EnvSpec

ROLLOUT_STEPS = 2000
"""Steps of the random rollout that measures unbounded dimensions."""
ROLLOUT_MARGIN = 0.25
"""Fraction of the visited span added on each side of an unbounded dimension's range."""


def is_image_space(space: spaces.Space) -> bool:
    """True for a picture: a uint8 Box of shape (H, W), or (H, W, C) with 1, 3 or 4 channels,
    at least 16 pixels wide and high (MiniGrid's 7×7 object codes are not a picture)."""
    if not isinstance(space, spaces.Box) or space.dtype != np.uint8:
        return False
    shape = space.shape
    if len(shape) == 3 and shape[2] in (1, 3, 4):
        shape = shape[:2]
    return len(shape) == 2 and min(shape) >= 16


def _kept(space: spaces.Space) -> spaces.Space | None:
    """``space`` without its parts that have no numbers (text), None when nothing is left."""
    if isinstance(space, spaces.Dict):
        parts = {k: p for k, s in space.spaces.items() if (p := _kept(s)) is not None}
        return spaces.Dict(parts) if parts else None
    if isinstance(space, spaces.Tuple):
        kept = [_kept(s) for s in space.spaces]
        return spaces.Tuple([p for p in kept if p is not None]) if any(kept) else None
    if isinstance(space, spaces.Box | spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary):
        return space
    return None


def _select(space: spaces.Space, kept: spaces.Space, obs: Any) -> Any:
    if isinstance(space, spaces.Dict):
        return {k: _select(space[k], kept[k], obs[k]) for k in kept.spaces}
    if isinstance(space, spaces.Tuple):
        parts = [(s, o) for s, o in zip(space.spaces, obs, strict=True) if _kept(s) is not None]
        return tuple(_select(s, k, o) for (s, o), k in zip(parts, kept.spaces, strict=True))
    return obs


def flat_observation_space(space: spaces.Space) -> spaces.Space:
    """The space the learners see for observations of ``space``."""
    return observation_adapter(space)[0]


def observation_adapter(space: spaces.Space) -> tuple[spaces.Space, Callable[[Any], Any]]:
    """The learners' space for ``space`` and the function from an observation to theirs."""
    if isinstance(space, spaces.Box | spaces.Discrete | spaces.MultiDiscrete):
        return space, lambda obs: obs
    kept = _kept(space)
    if kept is None:
        raise ValueError(
            f"env: the observation space {space} holds no numbers to learn from; the learners "
            "take Box, Discrete, MultiDiscrete, MultiBinary or a Dict or Tuple of them"
        )
    flat = spaces.flatten_space(kept)
    if isinstance(space, spaces.MultiBinary):
        return flat, lambda obs: spaces.flatten(space, obs)
    return flat, lambda obs: spaces.flatten(kept, _select(space, kept, obs))


def observation_ranges(spec: EnvSpec) -> tuple[np.ndarray, np.ndarray] | None:
    """Finite (low, high) per dimension of ``spec``'s flat Box observation; None otherwise."""
    return _ranges(spec.key, spec)


_CACHE: dict[str, tuple[np.ndarray, np.ndarray] | None] = {}


def _ranges(key: str, spec: EnvSpec) -> tuple[np.ndarray, np.ndarray] | None:
    if key in _CACHE:
        return _CACHE[key]
    env = spec.make(render_mode=None)
    try:
        space = env.observation_space
        if not isinstance(space, spaces.Box) or is_image_space(space):
            result = None
        else:
            result = _box_ranges(spec, env, space)
    finally:
        env.close()
    _CACHE[key] = result
    return result


def _box_ranges(spec: EnvSpec, env: Any, space: spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    low = np.asarray(space.low, np.float64).reshape(-1).copy()
    high = np.asarray(space.high, np.float64).reshape(-1).copy()
    study = spec.study
    for name, given, target in (
        ("observation_low", study.observation_low, low),
        ("observation_high", study.observation_high, high),
    ):
        if given is not None:
            if len(given) != target.size:
                from envs.spec import EnvError

                raise EnvError(
                    f"env_study.{name}: {len(given)} values for an observation of "
                    f"{target.size} dimensions; give one per dimension"
                )
            target[:] = given
    unbounded = ~(np.isfinite(low) & np.isfinite(high))
    if unbounded.any():
        seen_low, seen_high = _rollout(env, low.size)
        span = np.maximum(seen_high - seen_low, 1e-3)
        low = np.where(np.isfinite(low), low, seen_low - ROLLOUT_MARGIN * span)
        high = np.where(np.isfinite(high), high, seen_high + ROLLOUT_MARGIN * span)
    if np.any(high <= low):
        from envs.spec import EnvError

        raise EnvError(
            "env_study.observation_high: every high must exceed its low; "
            f"got low={low.tolist()}, high={high.tolist()}"
        )
    return low, high


def _rollout(env: Any, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest value per dimension over a seeded random rollout."""
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    lo = hi = np.asarray(obs, np.float64).reshape(-1)
    for step in range(ROLLOUT_STEPS):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        x = np.asarray(obs, np.float64).reshape(-1)
        lo, hi = np.minimum(lo, x), np.maximum(hi, x)
        if terminated or truncated:
            obs, _ = env.reset(seed=step + 1)
    finite = np.isfinite(lo) & np.isfinite(hi)
    return np.where(finite, lo, -1.0), np.where(finite, hi, 1.0)
