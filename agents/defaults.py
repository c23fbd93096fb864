"""Per-environment defaults: features, learners and their settings, in one readable place.

The numbers are the thesis's: Table 5.1 and 5.2.1 for the gridworld, 5.2.2 for the taxi,
Table 5.2 and 5.2.3 for Mountain Car, 5.3.3 for Lunar Lander; SARSA(lambda) accumulates its
eligibility traces as 3.2.1 writes. The weight C of the Simultaneous algorithms' traces comes
with the fusion (``agents.fusion.FUSION_C``), not from here. ``env_defaults`` fills every channel
an algorithm might have; ``algorithm_defaults`` holds what the thesis set per algorithm.
"""

from __future__ import annotations

import copy
from typing import Any

GREEDY = {"start": 0.0, "end": 0.0, "decay_episodes": None}
LAST_ACTION = {"rule": "last_k", "k": 1, "min_react": 0.2, "max_react": 0.9}
REACTION_WINDOW = {"rule": "uniform", "k": 1, "min_react": 0.2, "max_react": 0.9}

GRID_RBF = {"kind": "rbf", "dims": [0, 1]}
"""One Gaussian per cell over (row, col): smooth in the position, unlike one-hot."""
TAXI_RBF = {
    "kind": "product",
    "parts": [
        {"kind": "rbf", "dims": [0, 1], "width": 0.4},
        {"kind": "onehot", "dims": [2, 3, 4]},
    ],
}
"""RBFs over the taxi's position times one-hot of the picked passengers. Width 0.4 cells: with
the default of one cell, values leak through the walls and into the fires' neighbours, and
Advice and TAMER drive into fires that the thesis's models avoid (5.2.2, figure 5.6)."""
MC_TILES = {"kind": "tiles", "tilings": 8, "tiles": [8, 8]}
MC_RBF = {"kind": "rbf", "centres": [10, 10]}
NORMALISED = {"kind": "normalised"}

ENV_DEFAULTS: dict[str, dict[str, Any]] = {
    "gridworld": {
        "channels": {
            "q": {
                "kind": "sarsa",
                "features": {"kind": "onehot"},
                "alpha": 0.1,
                "gamma": 0.9,
                "lam": 0.9,
                "traces": "accumulating",
            },
            "f": {"kind": "tamer", "features": GRID_RBF, "alpha": 0.1},
            "a": {"kind": "advice", "features": GRID_RBF, "alpha": 0.01},
            "a_s": {"kind": "srl_table", "features": GRID_RBF},
        },
        "credit": LAST_ACTION,
        "policy": GREEDY,
    },
    "taxi": {
        "channels": {
            "q": {
                "kind": "sarsa",
                "features": {"kind": "onehot"},
                "alpha": 0.1,
                "gamma": 0.9,
                "lam": 0.9,
                "traces": "accumulating",
            },
            "f": {"kind": "tamer", "features": TAXI_RBF, "alpha": 0.01},
            "a": {"kind": "advice", "features": TAXI_RBF, "alpha": 0.01},
            "a_s": {"kind": "srl_table", "features": TAXI_RBF},
        },
        "credit": LAST_ACTION,
        "policy": GREEDY,
    },
    "mountain_car": {
        "channels": {
            "q": {
                "kind": "sarsa",
                "features": MC_TILES,
                "alpha": 0.01,
                "gamma": 1.0,
                "lam": 0.9,
                "traces": "accumulating",
            },
            "f": {"kind": "tamer", "features": MC_RBF, "alpha": 0.1},
            "a": {"kind": "advice", "features": MC_RBF, "alpha": 0.1},
            "a_s": {"kind": "srl_table", "features": MC_RBF},
        },
        "credit": {"rule": "last_k", "k": 5, "min_react": 0.2, "max_react": 0.9},
        "policy": GREEDY,
    },
    "lunar_lander": {
        "channels": {
            "q": {
                "kind": "dqn",
                "features": NORMALISED,
                "lr": 1e-3,
                "gamma": 0.99,
                "batch_size": 64,
                "target_update": 25,
            },
            "f": {"kind": "deep_tamer", "features": NORMALISED, "lr": 1e-3, "batch_size": 64},
            "a": {"kind": "deep_advice", "features": NORMALISED, "lr": 1e-3, "batch_size": 64},
            "a_s": {"kind": "srl_table", "features": NORMALISED},
        },
        "credit": REACTION_WINDOW,
        "policy": GREEDY,
    },
}

_SIM_Q = {"q": {"init": -120.0}}

ALGORITHM_DEFAULTS: dict[tuple[str, str], dict[str, Any]] = {
    ("gridworld", "srl"): {"q": {"init": -50.0}},
    ("taxi", "sarsa"): {"policy": {"start": 0.1, "end": 0.0}},
    ("mountain_car", "advised_tamer"): {"f": {"alpha": 0.05}, "a": {"alpha": 0.1}},
    ("mountain_car", "sim_advice"): {**_SIM_Q, "a": {"alpha": 0.1}},
    ("mountain_car", "sim_tamer"): {**_SIM_Q, "f": {"alpha": 0.05}},
    ("mountain_car", "sim"): {**_SIM_Q, "f": {"alpha": 0.05}, "a": {"alpha": 0.1}},
    ("mountain_car", "srl"): {"q": {"init": -120.0}},
    ("lunar_lander", "dqn"): {"policy": {"start": 0.5, "end": 0.0}},
    ("lunar_lander", "deep_tamer"): {"policy": {"start": 0.2, "end": 0.0}},
}
"""What the thesis set for one algorithm on one environment, over the env's defaults."""


def env_defaults(env: Any) -> dict[str, Any]:
    """The defaults of ``env`` (a name, a gymnasium id or an ``envs.EnvSpec``): the thesis's for
    its four envs, else chosen from the env's spaces (``agents/space_defaults.py``)."""
    name = env if isinstance(env, str) else env.env
    if name in ENV_DEFAULTS:
        return copy.deepcopy(ENV_DEFAULTS[name])
    from agents.space_defaults import space_env_defaults
    from envs import resolve_env

    return space_env_defaults(resolve_env(env))


def algorithm_defaults(env: Any, algorithm: str) -> dict[str, Any]:
    """The thesis's settings of ``algorithm`` on ``env`` (empty when it set nothing special);
    on other envs the space defaults' (``agents.space_defaults``)."""
    name = env if isinstance(env, str) else env.env
    if name not in ENV_DEFAULTS:
        from agents.space_defaults import space_algorithm_defaults

        return space_algorithm_defaults(name, algorithm)
    return copy.deepcopy(ALGORITHM_DEFAULTS.get((name, algorithm), {}))


def channel_defaults(base: dict[str, Any], channel: str, kind: str) -> dict[str, Any]:
    """Settings of learner ``kind`` in ``channel`` where the env's default is another kind: on
    the thesis's envs only the features carry over; on any other env the features fit the
    kind (``agents.space_defaults.learner_defaults``)."""
    if "deep" in base:
        from agents.space_defaults import learner_defaults

        return learner_defaults(base, channel, kind)
    return {"kind": kind, "features": base["channels"][channel]["features"]}
