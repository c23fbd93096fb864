"""The environments a participant watches, registered with gymnasium under ``coachable/``.

``make_env("mountain_car")`` or ``gymnasium.make("coachable/MountainCar-v0")`` give the same env.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym

from envs.study import StudyInfo

ENVS: dict[str, tuple[str, str]] = {
    "gridworld": ("coachable/Gridworld-v0", "envs.gridworld:Gridworld"),
    "taxi": ("coachable/Taxi-v0", "envs.taxi:Taxi"),
    "mountain_car": ("coachable/MountainCar-v0", "envs.mountain_car:MountainCar"),
    "lunar_lander": ("coachable/LunarLander-v0", "envs.lunar_lander:LunarLander"),
}
"""Coachable name -> (gymnasium id, entry point)."""

for _name, (_id, _entry) in ENVS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=_entry)


def env_class(name: str) -> type[gym.Env]:
    """The class of the environment called ``name``."""
    if name not in ENVS:
        raise ValueError(f"unknown environment {name!r}; known: {', '.join(ENVS)}")
    module, cls = ENVS[name][1].split(":")
    return getattr(importlib.import_module(module), cls)


def study_info(name: str) -> StudyInfo:
    """The study metadata of the environment called ``name``."""
    return env_class(name).study


def make_env(name: str, **kwargs: Any) -> gym.Env:
    """A fresh, unwrapped instance of the environment called ``name`` rendering RGB arrays."""
    kwargs.setdefault("render_mode", "rgb_array")
    return env_class(name)(**kwargs)


def env_name(env: gym.Env) -> str:
    """The Coachable name of an environment instance (wrapped or not)."""
    study = getattr(env.unwrapped, "study", None)
    if study is None:
        raise ValueError(f"{type(env.unwrapped).__name__} is not a Coachable environment")
    return study.name
