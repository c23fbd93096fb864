"""The environments a participant watches: the thesis's four, and any gymnasium env by reference.

The four are registered with gymnasium under ``coachable/``: ``make_env("mountain_car")`` or
``gymnasium.make("coachable/MountainCar-v0")`` give the same env. Any other env is named by a
gymnasium id (``"CartPole-v1"``, ``"minigrid:MiniGrid-DoorKey-5x5-v0"``) and made through an
``EnvSpec`` (``resolve_env``), which adds the study metadata gymnasium does not carry.
``make_env`` and ``study_info`` take a name, an id or an ``EnvSpec``.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym

from envs.spec import BUILTIN, EnvError, EnvSpec, env_spec_of, resolve_env
from envs.study import StudyInfo

ENVS: dict[str, tuple[str, str]] = BUILTIN
"""Coachable name -> (gymnasium id, entry point) of the thesis's four environments."""

for _name, (_id, _entry) in ENVS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_entry)


def env_class(name: str) -> type[gym.Env]:
    """The class of the built-in environment called ``name``."""
    if name not in ENVS:
        raise ValueError(f"unknown environment {name!r}; known: {', '.join(ENVS)}")
    module, cls = ENVS[name][1].split(":")
    return getattr(importlib.import_module(module), cls)


def study_info(env: str | EnvSpec) -> StudyInfo:
    """The study metadata of the environment ``env`` (a name, a gymnasium id or a reference)."""
    if isinstance(env, str) and env in ENVS:
        return env_class(env).study
    return resolve_env(env).study


def make_env(env: str | EnvSpec, **kwargs: Any) -> gym.Env:
    """A fresh environment rendering RGB arrays: a built-in one unwrapped, any other in the
    ``StudyEnv`` adapter; ``kwargs`` go to the built-in class or ``gymnasium.make``."""
    if isinstance(env, str) and env in ENVS:
        kwargs.setdefault("render_mode", "rgb_array")
        return env_class(env)(**kwargs)
    render_mode = kwargs.pop("render_mode", "rgb_array")
    return resolve_env(env).make(render_mode=render_mode, **kwargs)


def env_name(env: gym.Env) -> str:
    """The Coachable name of an environment instance (wrapped or not): a built-in name or the
    gymnasium id it was made from."""
    study = getattr(env.unwrapped, "study", None)
    if study is None:
        raise ValueError(f"{type(env.unwrapped).__name__} is not a Coachable environment")
    return study.name


__all__ = [
    "ENVS",
    "EnvError",
    "EnvSpec",
    "StudyInfo",
    "env_class",
    "env_name",
    "env_spec_of",
    "make_env",
    "resolve_env",
    "study_info",
]
