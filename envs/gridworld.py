"""The Gridworld of the thesis (5.1.1): three goals worth 1, 10 and 50, and -1 for every step."""

from __future__ import annotations

from functools import lru_cache
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from envs.grid import (
    GRID_ACTIONS,
    Cell,
    GridCanvas,
    GridEnv,
    Layout,
    Sprite,
    paint_chest,
    paint_coin,
    paint_coins,
    paint_smiley,
    paint_sprite,
)
from envs.study import StudyInfo

MAP = """
$...........
............
............
............
.......SSS..
###.########
#...#.....##
#T#.#.###.##
###...#...##
#.###.#.####
#o....#.....
"""
"""``#`` wall, ``.`` floor, ``S`` start area (floor), ``o`` coin, ``$`` coins, ``T`` chest."""

START = "S"
GOALS: dict[str, tuple[str, float]] = {
    "o": ("coin", 1.0),
    "$": ("coins", 10.0),
    "T": ("chest", 50.0),
}
"""Marker -> (goal name, reward for reaching it)."""
STEP_REWARD = -1.0
CELL_SIZE = 48


@lru_cache(maxsize=8)
def _canvas(layout: Layout, cell_size: int) -> tuple[GridCanvas, Sprite]:
    """The painted background of ``layout`` and the agent's sprite, shared by all instances."""
    canvas = GridCanvas(
        layout,
        cell_size,
        tints={START: "start"},
        fixtures={"o": paint_coin, "$": paint_coins, "T": paint_chest},
    )
    return canvas, paint_sprite(paint_smiley, cell_size)


class Gridworld(GridEnv):
    """
    ## Description

    The first grid of the thesis (5.1.1). The agent, a yellow smiley, starts somewhere in the
    green area and has to reach one of three goals: a single coin, a heap of coins, or a treasure
    chest. The black fields are walls it cannot pass. The cheap goals lie in far corners; the
    chest is nearest from every start cell, but it lies at the end of a short winding passage in
    the cellar below the hall, which an agent exploring on its own rarely takes. So an agent
    learning from the reward alone (greedy SARSA(λ), Q initialised to 0) usually settles for the
    coins, while a teacher leads it to the chest.

    ```
    $...........     #  wall              S  start area (floor)
    ............     .  floor             o  coin          (+1)
    ............                          $  coins         (+10)
    ............                          T  treasure chest (+50)
    .......SSS..
    ###.########
    #...#.....##
    #T#.#.###.##
    ###...#...##
    #.###.#.####
    #o....#.....
    ```

    Beyond the map's edge is wall too.

    ## Action Space

    `Discrete(4)`:

    | Num | Name    | Move            | Advice key |
    |-----|---------|-----------------|------------|
    | 0   | `up`    | one row up      | ArrowUp    |
    | 1   | `right` | one column right| ArrowRight |
    | 2   | `down`  | one row down    | ArrowDown  |
    | 3   | `left`  | one column left | ArrowLeft  |

    Moves are deterministic; a move into a wall leaves the agent where it is.

    ## Observation Space

    `MultiDiscrete([11, 12])`: `np.array([row, col], dtype=np.int64)`, row 0 at the top.

    ## Rewards

    +1, +10 or +50 for the step that reaches the coin, the coins or the chest; -1 for every
    other step.

    ## Starting State

    A cell of the green start area, uniformly at random. `reset(options={"cell": (row, col)})`
    starts on any free cell that is not a goal instead (for tests and demonstrations).

    ## Episode End

    1. Termination: a goal is reached; `info["goal"]` names it (`"coin"`, `"coins"`, `"chest"`).
    2. Truncation: 200 steps without reaching a goal.

    `info["goal"]` is None while no goal is reached.

    ## Rendering

    48-pixel cells: white floor, black walls, the green start area, the goals and the smiley.
    `planned_overlay(action)` puts four arrows around the smiley and lights the planned one.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 2}

    study: ClassVar[StudyInfo] = StudyInfo(
        name="gridworld",
        env_id="coachable/Gridworld-v0",
        title={"en": "Treasure hunt", "de": "Schatzsuche"},
        actions=GRID_ACTIONS,
        step_wait_ms=500,
        max_steps=200,
        interaction_limit=None,
        has_success=False,
    )

    def __init__(
        self,
        render_mode: str | None = None,
        layout: str = MAP,
        cell_size: int = CELL_SIZE,
        max_steps: int | None = None,
    ) -> None:
        super().__init__(render_mode, layout, cell_size, max_steps)
        self.start_cells: tuple[Cell, ...] = self.layout.cells(START)
        if not self.start_cells:
            raise ValueError(f"the layout has no start area ({START!r})")
        self.goals: dict[Cell, tuple[str, float]] = {
            cell: goal for marker, goal in GOALS.items() for cell in self.layout.cells(marker)
        }
        rows, cols = self.layout.shape
        self.observation_space = spaces.MultiDiscrete([rows, cols])
        self.agent: Cell = self.start_cells[0]
        self.elapsed_steps = 0

    def _observation(self) -> np.ndarray:
        return np.array(self.agent, dtype=np.int64)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Put the agent on a random start cell (or ``options["cell"]``); steps count from 0."""
        super().reset(seed=seed)
        cell = (options or {}).get("cell")
        if cell is None:
            self.agent = self.start_cells[int(self.np_random.integers(len(self.start_cells)))]
        else:
            cell = (int(cell[0]), int(cell[1]))
            if not self.observation_space.contains(np.array(cell, dtype=np.int64)):
                raise ValueError(f"start cell {cell} lies off the map")
            if self.layout.walls[cell] or cell in self.goals:
                raise ValueError(f"start cell {cell} is a wall or a goal")
            self.agent = cell
        self.elapsed_steps = 0
        return self._observation(), {"goal": None}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move one cell; a goal pays its reward and ends the episode, any other step costs 1."""
        self.agent = self.layout.move(self.agent, int(action))
        self.elapsed_steps += 1
        goal = self.goals.get(self.agent)
        terminated = goal is not None
        reward = goal[1] if goal is not None else STEP_REWARD
        truncated = not terminated and self.elapsed_steps >= self.max_steps
        info = {"goal": goal[0] if goal is not None else None}
        return self._observation(), reward, terminated, truncated, info

    @property
    def position(self) -> Cell:
        """The smiley's cell."""
        return self.agent

    def render_indexed(self) -> tuple[np.ndarray, bytes]:
        """The current frame as (index image uint8, palette bytes): background plus smiley."""
        canvas, smiley = _canvas(self.layout, self.cell_size)
        return canvas.frame(((smiley, self.agent),)), canvas.palette

    def canvas(self) -> GridCanvas:
        """The map's background and palette."""
        return _canvas(self.layout, self.cell_size)[0]
