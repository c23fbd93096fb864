"""A scripted MiniGrid DoorKey policy: the oracle that teaches the ``minigrid-doorkey`` study.

It reads only what the agent sees: MiniGrid's 7×7 egocentric view (object, colour and state per
cell; the agent at the bottom centre looking up, what it carries drawn in its own cell), as the
flattened observation Coachable gives the learners (the direction's one-hot, then the view).
It fetches the key, opens the door and walks to the goal, turning left to look around when
what it needs is out of sight. It keeps no memory, so it is made for the small grids, whose
rooms its view covers: it reaches the goal from every start state of MiniGrid-DoorKey-5x5-v0 and
-6x6-v0 it was tried on (300 each, in 10 and 12 steps on average;
``tests/envs/test_minigrid_policy.py`` draws fresh ones), of -8x8-v0 in 176 of 300, of
-16x16-v0 rarely.
"""

from __future__ import annotations

from typing import Any

import numpy as np

LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE, DONE = range(7)
"""MiniGrid's ``Actions``."""
EMPTY, FLOOR, DOOR, KEY, GOAL = 1, 3, 4, 5, 8
"""MiniGrid's object indices (``OBJECT_TO_IDX``) the policy looks for."""
OPEN = 0
"""The state index of an open door."""
VIEW = 7
AGENT = (VIEW // 2, VIEW - 1)
"""The agent's cell in its own view: bottom centre, looking towards smaller y."""


def view_of(observation: Any) -> np.ndarray:
    """The (x, y, [object, colour, state]) view inside a flattened DoorKey observation."""
    flat = np.asarray(observation).reshape(-1)
    return flat[flat.size - VIEW * VIEW * 3 :].astype(int).reshape(VIEW, VIEW, 3)


def door_key(observation: Any) -> int:
    """The next action towards the key, then the door, then the goal."""
    view = view_of(observation)
    objects, states = view[:, :, 0], view[:, :, 2]
    carrying = objects[AGENT] == KEY
    goal = _find(objects == GOAL)
    door = _find(objects == DOOR)
    door_open = door is not None and states[door] == OPEN
    if goal is not None:
        return _towards(goal, FORWARD, objects, states)
    if door_open:
        return _towards(door, FORWARD, objects, states)
    if not carrying and (key := _find(objects == KEY)) is not None:
        return _towards(key, PICKUP, objects, states)
    if carrying and door is not None:
        return _towards(door, TOGGLE, objects, states)
    return LEFT  # look around for what is needed next


def _find(mask: np.ndarray) -> tuple[int, int] | None:
    """The nearest visible cell where ``mask`` holds (the agent's own cell excluded)."""
    mask = mask.copy()
    mask[AGENT] = False
    cells = np.argwhere(mask)
    if not len(cells):
        return None
    distance = np.abs(cells - np.array(AGENT)).sum(axis=1)
    x, y = cells[int(np.argmin(distance))]
    return int(x), int(y)


def _towards(target: tuple[int, int], act: int, objects: np.ndarray, states: np.ndarray) -> int:
    """Walk level with ``target``, face it, and ``act`` on it from the next cell."""
    ahead = (AGENT[0], AGENT[1] - 1)
    right = target[0] - AGENT[0]
    forward = AGENT[1] - target[1]
    free = objects[ahead] in (EMPTY, FLOOR, GOAL) or (
        objects[ahead] == DOOR and states[ahead] == OPEN
    )
    if right == 0 and forward == 1:
        return act
    if forward >= 1 and free and (right != 0 or forward > 1):
        return FORWARD
    if right != 0:
        return LEFT if right < 0 else RIGHT
    return LEFT
