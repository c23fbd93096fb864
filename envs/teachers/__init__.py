"""Simulated teachers: the thesis's oracles per environment, policy oracles for any other env,
and the human-like teacher model."""

from __future__ import annotations

import importlib
from collections.abc import Sequence

from envs.teachers.base import Interaction, Oracle, StepView, Teacher

ORACLES: dict[str, str] = {
    "gridworld": "envs.teachers.grid_oracles:GridworldOracle",
    "taxi": "envs.teachers.grid_oracles:TaxiOracle",
    "mountain_car": "envs.teachers.mountain_car_oracle:MountainCarOracle",
    "lunar_lander": "envs.teachers.lunar_lander_oracle:LunarLanderOracle",
}
"""Environment name -> the oracle that teaches it."""


def make_oracle(
    env: str, actions: Sequence[Sequence[float]] | None = None, field: str = "teacher.oracle"
) -> Oracle:
    """The oracle called ``env``: a built-in env's own, or a policy oracle
    (``envs.teachers.policy_oracle``: ``"module:callable"`` or a model file), whose actions
    ``actions`` maps onto a discretised env's when given; errors name ``field``."""
    if env in ORACLES and actions is None:
        module, cls = ORACLES[env].split(":")
        return getattr(importlib.import_module(module), cls)()
    if env in ORACLES or ":" in env or env.endswith(".zip"):
        from envs.teachers.policy_oracle import policy_oracle

        return policy_oracle(env, actions, field)
    raise ValueError(
        f"{field}: no oracle for environment {env!r}; known: {', '.join(ORACLES)}; for another env "
        "name a policy as 'module:callable' or a model file (.zip)"
    )


__all__ = ["ORACLES", "Interaction", "Oracle", "StepView", "Teacher", "make_oracle"]
