"""Any gymnasium env with the interface of Coachable's own: study metadata, success, overlay.

``StudyEnv`` holds the env ``gymnasium.make`` built and is itself the ``unwrapped`` env the
episode loop, the teachers and the server look at: ``study`` is the reference's metadata,
``info["success"]`` follows its success rule, discrete actions of a discretised ``Box`` are
executed as their continuous values, observations are flattened as ``envs.observation`` says,
and episodes end after ``study.max_steps`` steps. A MiniGrid env's frames are drawn again only
where a tile changed (``envs.minigrid_frames``), the same pixels as its ``render()``.
``planned_overlay`` is None: the page shows the planned action beside the frame instead of
drawing on it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from envs.minigrid_frames import minigrid_frames
from envs.observation import observation_adapter
from envs.success import success_rule

if TYPE_CHECKING:
    from envs.spec import EnvSpec


class StudyEnv(gym.Env):
    """
    ## Description

    A gymnasium env as a study shows it. Dynamics, rewards and rendering are the inner env's
    (``inner``); the reference (``env_spec``) adds what a study needs.

    ## Action Space

    ``Discrete(n)``: the inner env's discrete actions, or the points of a discretised ``Box``
    (``study.action_values``), executed as those points.

    ## Observation Space

    The inner env's, with ``Dict``/``Tuple`` observations flattened (``envs.observation``).

    ## Episode End

    The inner env's termination and truncation, and truncation after ``max_steps`` steps.
    ``info["success"]`` is the success rule's verdict on the latest step.
    """

    def __init__(self, env_spec: EnvSpec, inner: gym.Env, max_steps: int | None = None) -> None:
        self.env_spec = env_spec
        self.inner = inner
        self.study = env_spec.study
        self.max_steps = self.study.max_steps if max_steps is None else int(max_steps)
        self.action_space = spaces.Discrete(len(self.study.actions))
        self.observation_space, self._observe = observation_adapter(inner.observation_space)
        self.render_mode = inner.render_mode
        self.metadata = dict(inner.metadata or {})
        self._values = (
            None
            if self.study.action_values is None
            else np.asarray(self.study.action_values, dtype=inner.action_space.dtype)
        )
        self._success = success_rule(self.study.success) if self.study.success else None
        self.elapsed_steps = 0
        self.ret = 0.0
        self._frames = minigrid_frames(inner)
        """MiniGrid's frames drawn again only where a tile changed (None: any other env)."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """The inner env's reset; the step count and return restart."""
        super().reset(seed=seed)
        obs, info = self.inner.reset(seed=seed, options=options)
        self.elapsed_steps, self.ret = 0, 0.0
        return self._observe(obs), {**info, "success": False}

    def executed(self, action: int) -> Any:
        """What the inner env is given for discrete ``action``."""
        if self._values is None:
            return int(action)
        return self._values[int(action)].copy()

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One inner step of ``action``, judged by the success rule."""
        obs, reward, terminated, truncated, info = self.inner.step(self.executed(action))
        self.elapsed_steps += 1
        self.ret += float(reward)
        truncated = bool(truncated) or self.elapsed_steps >= self.max_steps
        success = bool(info.get("success", False))
        if self._success is not None:
            success = self._success(float(reward), self.ret, terminated, truncated, info)
        return (
            self._observe(obs),
            float(reward),
            bool(terminated),
            truncated,
            {
                **info,
                "success": success,
            },
        )

    def render(self) -> np.ndarray | None:
        """The inner env's frame (an RGB array in ``rgb_array`` mode)."""
        if self._frames is not None:
            return self._frames.render()
        return self.inner.render()

    def planned_overlay(self, action: int | None) -> None:
        """No overlay is drawn on a generic env's frame."""
        return None

    def close(self) -> None:
        """Close the inner env."""
        self.inner.close()
        super().close()
