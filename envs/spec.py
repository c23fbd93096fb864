"""The env reference of a study condition or an experiment: which env, made how, shown how.

A researcher names an env by one of the thesis's four names (``"mountain_car"``) or by a gymnasium
id, in gymnasium's ``"module:EnvId"`` form when a package must be imported to register it
(``"minigrid:MiniGrid-DoorKey-5x5-v0"``, ``"CartPole-v1"``). ``env_kwargs`` go to
``gymnasium.make``; ``env_study`` sets what a study needs and gymnasium does not say (labels, keys,
pace, success rule, discretisation; ``envs.study_fields`` lists every field). ``resolve_env``
checks all three at once, before a study opens or a simulation starts, and gives an ``EnvSpec``:
frozen, JSON round-tripping (for the database and worker processes), with ``.study`` and
``.make()``.
"""

from __future__ import annotations

import copy
import difflib
import functools
import importlib.util
import json
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from envs.study import StudyInfo

BUILTIN: dict[str, tuple[str, str]] = {
    "gridworld": ("coachable/Gridworld-v0", "envs.gridworld:Gridworld"),
    "taxi": ("coachable/Taxi-v0", "envs.taxi:Taxi"),
    "mountain_car": ("coachable/MountainCar-v0", "envs.mountain_car:MountainCar"),
    "lunar_lander": ("coachable/LunarLander-v0", "envs.lunar_lander:LunarLander"),
}
"""Coachable name -> (gymnasium id, entry point) of the thesis's four environments."""

PACKAGES: dict[str, str] = {
    "ale_py": "ale-py",
    "highway_env": "highway-env",
    "minigrid": "minigrid",
    "Box2D": "box2d",
    "pygame": "pygame",
}
"""Module -> the distribution that installs it, for the "not installed" message."""


class EnvError(ValueError):
    """A problem with an env reference; the message starts with the field (env, env_kwargs,
    env_study.KEY) and says what to do."""


@dataclass(frozen=True)
class EnvSpec:
    """A checked env reference: the env string, ``gymnasium.make`` keywords, study fields."""

    env: str
    """One of the four names or a gymnasium id (``"module:EnvId"``)."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of ``gymnasium.make`` (or of the built-in env's class)."""
    study_fields: dict[str, Any] = field(default_factory=dict)
    """The ``env_study`` table as written (``envs.study_fields``)."""

    @property
    def builtin(self) -> bool:
        """True for the thesis's four environments."""
        return self.env in BUILTIN

    @property
    def name(self) -> str:
        """The env's name in configurations and data: a built-in name, else the env string."""
        return self.env

    @property
    def key(self) -> str:
        """A canonical JSON text of the reference (equal references, equal keys)."""
        return json.dumps(self.to_json(), sort_keys=True, default=str)

    def __hash__(self) -> int:
        return hash(self.key)

    @property
    def study(self) -> StudyInfo:
        """The study metadata: the env's own defaults with ``env_study`` applied."""
        return _study(self.key, self)

    def continuous_action(self, action: int) -> list[float] | None:
        """The continuous action discrete ``action`` executes, or None if actions are discrete."""
        values = self.study.action_values
        return None if values is None else list(values[int(action)])

    def make(self, render_mode: str | None = "rgb_array", **overrides: Any) -> gym.Env:
        """A fresh env with the interface of the four (``.unwrapped.study``, ``info["success"]``,
        ``planned_overlay``); ``overrides`` such as ``max_steps`` win over the reference."""
        if self.builtin:
            from envs import env_class

            kwargs = {**self.kwargs, **overrides}
            if render_mode is not None:
                kwargs.setdefault("render_mode", render_mode)
            env = env_class(self.env)(**kwargs)
            if self.study_fields:
                env.study = self.study  # shadows the class's metadata for this instance
            env.env_spec = self
            return env
        from envs.adapter import StudyEnv

        max_steps = overrides.pop("max_steps", None)
        kwargs = {**self.kwargs, **overrides}
        if max_steps is not None or "max_steps" in self.study_fields:
            # gymnasium's own time limit must not end an episode before the study's does.
            kwargs["max_episode_steps"] = max_steps or self.study.max_steps
        inner = gym_make(self.env, kwargs, render_mode)
        return StudyEnv(self, inner, max_steps=max_steps)

    def to_json(self) -> dict[str, Any]:
        """``{"env", "env_kwargs", "env_study"}``, as a study file or an experiment writes it."""
        return {
            "env": self.env,
            "env_kwargs": copy.deepcopy(self.kwargs),
            "env_study": copy.deepcopy(self.study_fields),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> EnvSpec:
        """The reference :meth:`to_json` wrote, checked again."""
        return resolve_env(data["env"], data.get("env_kwargs"), data.get("env_study"))


def _canonical(env: str) -> str:
    for name, (env_id, _) in BUILTIN.items():
        if env == env_id:
            return name
    return env


def resolve_env(
    env: str | EnvSpec,
    env_kwargs: dict[str, Any] | None = None,
    env_study: dict[str, Any] | None = None,
) -> EnvSpec:
    """The checked reference of ``env`` with ``env_kwargs`` and ``env_study``; an ``EnvError``
    names the field at fault and what to do (a bad id, a missing package, a bad setting)."""
    if isinstance(env, EnvSpec):
        if env_kwargs is None and env_study is None:
            return env
        env = env.env
    if not isinstance(env, str) or not env.strip():
        raise EnvError(
            f"env: expected one of {', '.join(BUILTIN)} or a gymnasium id such as "
            f"'CartPole-v1' or 'minigrid:MiniGrid-DoorKey-5x5-v0', got {env!r}"
        )
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise EnvError(f"env_kwargs: expected a table of gymnasium.make keywords: {env_kwargs!r}")
    if env_study is not None and not isinstance(env_study, dict):
        raise EnvError(f"env_study: expected a table of study fields, got {env_study!r}")
    spec = EnvSpec(_canonical(env.strip()), dict(env_kwargs or {}), dict(env_study or {}))
    spec.study  # noqa: B018 -- builds and checks everything now, not when a participant arrives
    return spec


@functools.lru_cache(maxsize=256)
def _cached_study(key: str) -> StudyInfo:
    from envs.study_fields import build_study

    data = json.loads(key)
    spec = EnvSpec(data["env"], data["env_kwargs"], data["env_study"])
    return build_study(spec)


def _study(key: str, spec: EnvSpec) -> StudyInfo:
    return _cached_study(key)


def gym_make(env: str, kwargs: dict[str, Any], render_mode: str | None) -> gym.Env:
    """``gymnasium.make(env, **kwargs)``, its failures as ``EnvError`` saying what to do."""
    kwargs = dict(kwargs)
    if render_mode is not None:
        kwargs.setdefault("render_mode", render_mode)
    try:
        return gym.make(env, **kwargs)
    except ModuleNotFoundError as err:
        named = env.split(":", 1)[0] if ":" in env else (err.name or "")
        module = named.split(".")[0]
        if module and importlib.util.find_spec(module) is not None:
            raise EnvError(
                f"env: {env!r}: the module {named!r} does not exist in the installed "
                f"package {module!r}; check the part before the colon"
            ) from None
        package = PACKAGES.get(module, module)
        raise EnvError(
            f"env: {env!r} needs the Python package {package!r}, which is not installed; "
            f"install it (pip install {package}, or pip install 'coachable[envs]' for "
            "minigrid, ale-py and highway-env)"
        ) from None
    except gym.error.Error as err:
        if isinstance(err, gym.error.NameNotFound | gym.error.VersionNotFound):
            raise EnvError(_unknown_id(env, str(err))) from None
        raise EnvError(f"env: gymnasium cannot make {env!r}: {err}") from None
    except TypeError as err:
        raise EnvError(f"env_kwargs: {env!r} does not take these keywords: {err}") from None


def _unknown_id(env: str, reason: str) -> str:
    bare = env.split(":", 1)[-1]
    close = difflib.get_close_matches(bare, list(gym.registry) + list(BUILTIN), n=3)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    if ":" not in env and not close:
        hint += (
            " If a package registers it, name the package first, e.g. "
            f"'minigrid:{bare}' or 'ale_py:{bare}'."
        )
    return (
        f"env: no environment {env!r} ({reason.rstrip('.')}); expected one of "
        f"{', '.join(BUILTIN)} or a registered gymnasium id.{hint}"
    )


def env_spec_of(env: gym.Env) -> EnvSpec:
    """The reference an env instance (wrapped or not) was made from."""
    base = env.unwrapped
    spec = getattr(base, "env_spec", None)
    if spec is not None:
        return spec
    study = getattr(base, "study", None)
    if study is None:
        raise ValueError(f"{type(base).__name__} is not a Coachable environment")
    return EnvSpec(study.name)
