"""What Coachable knows of popular env families: action names and labels, pace, success, ranges.

Each family is recognised by what its env object offers (ALE's ``get_action_meanings``, MiniGrid's
``Actions`` enum, highway-env's ``action_type``), never by importing its package, so an env family
that is not installed costs nothing.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from envs.study import ActionInfo

ALE_WORDS: dict[str, tuple[str, str, str]] = {
    "NOOP": ("No-op", "Nichts", "•"),
    "FIRE": ("Fire", "Feuer", "✹"),
    "UP": ("Up", "Hoch", "↑"),
    "DOWN": ("Down", "Runter", "↓"),
    "LEFT": ("Left", "Links", "←"),
    "RIGHT": ("Right", "Rechts", "→"),
}
"""ALE's action words -> English label, German label, glyph."""
ARROWS = {"UP": "ArrowUp", "DOWN": "ArrowDown", "LEFT": "ArrowLeft", "RIGHT": "ArrowRight"}
ICONS = {"UP": "arrow-up", "DOWN": "arrow-down", "LEFT": "arrow-left", "RIGHT": "arrow-right"}

MINIGRID_ACTIONS: dict[str, tuple[str, str, str, str, tuple[str, ...]]] = {
    "left": ("Turn left", "Links drehen", "↺", "arrow-left", ("ArrowLeft",)),
    "right": ("Turn right", "Rechts drehen", "↻", "arrow-right", ("ArrowRight",)),
    "forward": ("Forward", "Vorwärts", "↑", "arrow-up", ("ArrowUp",)),
    "pickup": ("Pick up", "Aufheben", "P", "dot", ("p",)),
    "drop": ("Drop", "Ablegen", "D", "dot", ("d",)),
    "toggle": ("Toggle", "Betätigen", "T", "dot", ("t",)),
    "done": ("Done", "Fertig", "•", "dot", ("Enter",)),
}
"""MiniGrid's ``Actions`` -> English, German, glyph, icon, keys."""
MINIGRID_IMAGE_HIGH = (10, 5, 2)
"""The largest object, colour and state index in MiniGrid's encoded view (``OBJECT_TO_IDX``,
``COLOR_TO_IDX``, ``STATE_TO_IDX``): the declared bound 255 would waste the feature ranges."""

HIGHWAY_ACTIONS: dict[str, tuple[str, str, str, str, tuple[str, ...]]] = {
    "LANE_LEFT": ("Lane left", "Spur links", "←", "arrow-left", ("ArrowLeft",)),
    "IDLE": ("Keep going", "Weiter so", "•", "dot", ("5",)),
    "LANE_RIGHT": ("Lane right", "Spur rechts", "→", "arrow-right", ("ArrowRight",)),
    "FASTER": ("Faster", "Schneller", "▲", "arrow-up", ("w",)),
    "SLOWER": ("Slower", "Langsamer", "▼", "arrow-down", ("s",)),
}


CLASSIC_ACTIONS: dict[str, tuple[tuple[str, str, str, str, str, tuple[str, ...]], ...]] = {
    "CartPoleEnv": (
        ("left", "Push left", "Nach links", "←", "arrow-left", ("ArrowLeft",)),
        ("right", "Push right", "Nach rechts", "→", "arrow-right", ("ArrowRight",)),
    ),
    "AcrobotEnv": (
        ("minus", "Torque −1", "Drehmoment −1", "↺", "arrow-left", ("ArrowLeft",)),
        ("none", "No torque", "Kein Drehmoment", "•", "dot", ("ArrowDown",)),
        ("plus", "Torque +1", "Drehmoment +1", "↻", "arrow-right", ("ArrowRight",)),
    ),
    "MountainCarEnv": (
        ("left", "Left", "Links", "←", "arrow-left", ("ArrowLeft",)),
        ("none", "No acceleration", "Nicht beschleunigen", "•", "dot", ("ArrowDown",)),
        ("right", "Right", "Rechts", "→", "arrow-right", ("ArrowRight",)),
    ),
}
"""Gymnasium's classic control envs with discrete actions, by class: name, English, German,
glyph, icon, keys per action."""
CLASSIC_DIMENSIONS: dict[str, tuple[str, ...]] = {
    "Continuous_MountainCarEnv": ("throttle",),
    "PendulumEnv": ("torque",),
}
"""Names of the action dimensions of gymnasium's continuous classic control envs."""


def known_actions(env: Any) -> tuple[ActionInfo, ...] | None:
    """The actions of an ALE, MiniGrid, highway-env or classic control env (unwrapped)."""
    classic = CLASSIC_ACTIONS.get(type(env).__name__)
    if classic is not None:
        return tuple(
            ActionInfo(name, {"en": en, "de": de}, glyph, icon, keys, noop=name == "none")
            for name, en, de, glyph, icon, keys in classic
        )
    if hasattr(env, "get_action_meanings"):
        return tuple(_ale_action(i, m) for i, m in enumerate(env.get_action_meanings()))
    actions = getattr(env, "actions", None)
    if isinstance(actions, type) and all(a.name in MINIGRID_ACTIONS for a in actions):
        return tuple(_table_action(MINIGRID_ACTIONS, a.name.lower(), a.name) for a in actions)
    indexes = getattr(getattr(env, "action_type", None), "actions_indexes", None)
    if isinstance(indexes, dict) and all(k in HIGHWAY_ACTIONS for k in indexes):
        ordered = sorted(indexes, key=indexes.get)
        return tuple(_table_action(HIGHWAY_ACTIONS, k, k.lower()) for k in ordered)
    return None


def _ale_action(index: int, meaning: str) -> ActionInfo:
    words = re.findall("NOOP|FIRE|UP|DOWN|LEFT|RIGHT", meaning)
    en = " + ".join(ALE_WORDS[w][0] for w in words) or meaning.title()
    de = " + ".join(ALE_WORDS[w][1] for w in words) or meaning.title()
    glyph = "".join(ALE_WORDS[w][2] for w in words) or "•"
    keys: tuple[str, ...] = (str(index + 1),) if index < 9 else ()
    if len(words) == 1 and words[0] in ARROWS:
        keys = (ARROWS[words[0]], *keys)
    icon = ICONS.get(words[0], "dot") if len(words) == 1 else "dot"
    return ActionInfo(meaning.lower(), {"en": en, "de": de}, glyph, icon, keys, meaning == "NOOP")


def _table_action(table: dict[str, tuple], key: str, name: str) -> ActionInfo:
    en, de, glyph, icon, keys = table[key]
    noop = key in ("done", "IDLE")
    return ActionInfo(name.lower(), {"en": en, "de": de}, glyph, icon, keys, noop)


def known_defaults(env: Any) -> dict[str, Any]:
    """Pace, success rule, action dimensions and observation ranges Coachable knows for the
    env's family."""
    dimensions = CLASSIC_DIMENSIONS.get(type(env).__name__)
    if type(env).__name__ == "Continuous_MountainCarEnv":
        return {"dimensions": list(dimensions), "success": "terminated"}  # at the flag
    if dimensions is not None:
        return {"dimensions": list(dimensions)}
    if type(env).__name__ == "CartPoleEnv":
        return {"success": "truncated"}  # the pole stayed up for the whole episode
    actions = getattr(env, "actions", None)
    if isinstance(actions, type) and all(a.name in MINIGRID_ACTIONS for a in actions):
        low, high = _minigrid_ranges(env)
        return {
            "step_wait_ms": 400,
            "success": "reward>0",
            "observation_low": low,
            "observation_high": high,
        }
    if hasattr(env, "get_action_meanings"):
        return {"step_wait_ms": 67}
    return {}


def _minigrid_ranges(env: Any) -> tuple[tuple[float, ...] | None, tuple[float, ...] | None]:
    from gymnasium import spaces

    from envs.observation import flat_observation_space

    space = env.observation_space
    if not isinstance(space, spaces.Dict) or "image" not in space.spaces:
        return None, None
    image = space["image"]
    high = np.broadcast_to(np.asarray(MINIGRID_IMAGE_HIGH, image.dtype), image.shape)
    narrowed = spaces.Dict({**space.spaces, "image": spaces.Box(0, high, dtype=image.dtype)})
    flat = flat_observation_space(narrowed)
    return tuple(float(v) for v in flat.low), tuple(float(v) for v in flat.high)
