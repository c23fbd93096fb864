"""The thesis's oracles for the two grids (5.1.1, 5.1.2): shortest-path feedback, optimal advice.

Feedback is +1 for a move that brings the agent strictly nearer to what it should reach next (by
shortest path around the walls), else -1. Advice is the action of the optimal policy of the true
reward, found by value iteration; ties go to the first action in action order, so the oracle
prescribes one action per state, always the same. Both are planned once per layout and kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from envs.grid import MOVES, Cell, Layout, bfs_distances, value_iteration
from envs.gridworld import GOALS, STEP_REWARD
from envs.taxi import DELIVERY_REWARD, FIRE, FIRE_REWARD, GOAL, PASSENGER
from envs.taxi import STEP_REWARD as TAXI_STEP_REWARD

TAXI_GAMMA = 0.99
"""Discount of the taxi's planning. With gamma = 1 and no step cost every route that delivers
all passengers in the end is worth 15, so the planner would not prefer short routes, and
wandering about ties with driving; gamma < 1 makes every step cost a little. With 0.99,
15 * 0.99**k still beats the 3 of two passengers for any detour k < 160 steps, longer than any
route in the grid, so delivering all three stays the best plan."""


@dataclass(frozen=True)
class GridPlan:
    """What an oracle knows about one layout: distances for feedback, a policy for advice."""

    distances: np.ndarray
    """Steps to the current target, per target situation and cell (inf: unreachable)."""
    policy: np.ndarray
    """The prescribed action per state."""


def _free_cells(layout: Layout) -> list[Cell]:
    """Every cell that is not a wall, in reading order (the states of the planners)."""
    return [(int(r), int(c)) for r, c in np.argwhere(~layout.walls)]


def gridworld_plan(layout: Layout) -> GridPlan:
    """Distances to the nearest goal and the optimal policy (gamma = 1) of a gridworld layout.

    Every step costs 1 and every state can reach a goal, so the undiscounted return is finite
    and the optimal policy goes for the goal that pays most after its path's cost.
    """
    goals = {cell: reward for marker, (_, reward) in GOALS.items() for cell in layout.cells(marker)}
    distances = bfs_distances(layout.walls, goals)

    cells = _free_cells(layout)
    index = {cell: i for i, cell in enumerate(cells)}
    n_actions = len(MOVES)
    next_state = np.zeros((len(cells), n_actions), dtype=np.int64)
    reward = np.full((len(cells), n_actions), STEP_REWARD)
    terminal = np.zeros((len(cells), n_actions), dtype=bool)
    for i, cell in enumerate(cells):
        for a in range(n_actions):
            nxt = layout.move(cell, a)
            next_state[i, a] = index[nxt]
            if nxt in goals:
                reward[i, a], terminal[i, a] = goals[nxt], True
    _, state_policy = value_iteration(next_state, reward, terminal, gamma=1.0)
    policy = np.zeros(layout.shape, dtype=np.int64)
    for cell, i in index.items():
        policy[cell] = state_policy[i]
    return GridPlan(distances, policy)


def taxi_plan(layout: Layout) -> GridPlan:
    """Distances to the nearest waiting passenger (or the goal) and the taxi's optimal policy.

    ``distances[flags]`` holds, for the passengers picked as the bits of ``flags`` tell, the steps
    to the nearest passenger still waiting, or to the goal once all are picked. Fires are
    impassable for these distances; while passengers wait the goal is too, since driving onto it
    ends the episode. ``policy[row, col, flags]`` is optimal over position × picked passengers.
    """
    passengers = layout.cells(PASSENGER)
    goal = layout.cell(GOAL)
    fires = set(layout.cells(FIRE))
    n_flags = 2 ** len(passengers)
    all_picked = n_flags - 1

    fire_walls = layout.walls | layout.mask(FIRE)
    goal_walls = fire_walls | layout.mask(GOAL)
    distances = np.stack(
        [
            bfs_distances(goal_walls, [p for i, p in enumerate(passengers) if not flags >> i & 1])
            if flags != all_picked
            else bfs_distances(fire_walls, [goal])
            for flags in range(n_flags)
        ]
    )

    cells = _free_cells(layout)
    index = {cell: i for i, cell in enumerate(cells)}
    n_actions = len(MOVES)
    n_states = len(cells) * n_flags
    next_state = np.zeros((n_states, n_actions), dtype=np.int64)
    reward = np.full((n_states, n_actions), TAXI_STEP_REWARD)
    terminal = np.zeros((n_states, n_actions), dtype=bool)
    for i, cell in enumerate(cells):
        for flags in range(n_flags):
            s = i * n_flags + flags
            for a in range(n_actions):
                nxt = layout.move(cell, a)
                next_flags = flags
                if nxt in fires:
                    reward[s, a], terminal[s, a] = FIRE_REWARD, True
                elif nxt == goal:
                    reward[s, a], terminal[s, a] = DELIVERY_REWARD[flags.bit_count()], True
                elif nxt in passengers:
                    next_flags |= 1 << passengers.index(nxt)
                next_state[s, a] = index[nxt] * n_flags + next_flags
    _, state_policy = value_iteration(next_state, reward, terminal, gamma=TAXI_GAMMA)
    policy = np.zeros((*layout.shape, n_flags), dtype=np.int64)
    for cell, i in index.items():
        policy[cell] = state_policy[i * n_flags : (i + 1) * n_flags]
    return GridPlan(distances, policy)


def _cell(state: Any) -> Cell:
    """The (row, col) at the front of a grid observation."""
    return int(state[0]), int(state[1])


def _flags(state: Any) -> int:
    """The picked-passenger flags of a taxi observation as bits: passenger i is bit i."""
    return sum(int(bool(p)) << i for i, p in enumerate(state[2:]))


class GridworldOracle:
    """The gridworld's oracle: +1 for a move nearer to the nearest goal, advice towards the best.

    The nearest goal and the best goal agree from the start area (the chest), so both channels
    lead the agent there. Next to the coin in the cellar the coin is the nearest goal: feedback
    rewards heading for it while advice still heads for the chest.
    """

    default_probability: ClassVar[float] = 0.5
    """The thesis's chance per step that the oracle interacts on the grids (5.1.1)."""

    def __init__(self) -> None:
        self._plans: dict[Layout, GridPlan] = {}

    def plan(self, env: Any) -> GridPlan:
        """The (cached) plan of the env's layout; ``env`` may be wrapped."""
        layout = env.unwrapped.layout
        if layout not in self._plans:
            self._plans[layout] = gridworld_plan(layout)
        return self._plans[layout]

    def feedback(self, env: Any, state: Any, action: int) -> int:
        """+1 if ``action`` strictly shortens the way to the nearest goal, else -1."""
        distances = self.plan(env).distances
        cell = _cell(state)
        nxt = env.unwrapped.layout.move(cell, int(action))
        return 1 if distances[nxt] < distances[cell] else -1

    def advice(self, env: Any, state: Any) -> int:
        """The optimal action of the true reward in ``state``."""
        return int(self.plan(env).policy[_cell(state)])


class TaxiOracle:
    """The taxi's oracle: +1 for a move nearer to the next passenger (then the goal); best advice.

    Feedback only looks at the nearest waiting passenger, fires counted as walls; advice follows
    the optimal policy of the true reward, which never drives into a fire.
    """

    default_probability: ClassVar[float] = 0.5
    """The thesis's chance per step that the oracle interacts on the grids (5.1.2)."""

    def __init__(self) -> None:
        self._plans: dict[Layout, GridPlan] = {}

    def plan(self, env: Any) -> GridPlan:
        """The (cached) plan of the env's layout; ``env`` may be wrapped."""
        layout = env.unwrapped.layout
        if layout not in self._plans:
            self._plans[layout] = taxi_plan(layout)
        return self._plans[layout]

    def feedback(self, env: Any, state: Any, action: int) -> int:
        """+1 if ``action`` strictly shortens the way to the next target, else -1."""
        distances = self.plan(env).distances[_flags(state)]
        cell = _cell(state)
        nxt = env.unwrapped.layout.move(cell, int(action))
        return 1 if distances[nxt] < distances[cell] else -1

    def advice(self, env: Any, state: Any) -> int:
        """The optimal action in ``state`` (position and picked passengers)."""
        return int(self.plan(env).policy[(*_cell(state), _flags(state))])
