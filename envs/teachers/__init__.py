"""Simulated teachers: the thesis's oracles per environment and the human-like teacher model."""

from __future__ import annotations

import importlib

from envs.teachers.base import Interaction, Oracle, StepView, Teacher

ORACLES: dict[str, str] = {
    "gridworld": "envs.teachers.grid_oracles:GridworldOracle",
    "taxi": "envs.teachers.grid_oracles:TaxiOracle",
    "mountain_car": "envs.teachers.mountain_car_oracle:MountainCarOracle",
    "lunar_lander": "envs.teachers.lunar_lander_oracle:LunarLanderOracle",
}
"""Environment name -> the oracle that teaches it."""


def make_oracle(env: str) -> Oracle:
    """The oracle of the environment called ``env``."""
    if env not in ORACLES:
        raise ValueError(f"no oracle for environment {env!r}; known: {', '.join(ORACLES)}")
    module, cls = ORACLES[env].split(":")
    return getattr(importlib.import_module(module), cls)()


__all__ = ["ORACLES", "Interaction", "Oracle", "StepView", "Teacher", "make_oracle"]
