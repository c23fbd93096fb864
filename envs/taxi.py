"""The taxi like Gridworld with Holes (thesis 5.1.2): collect three passengers, avoid fires."""

from __future__ import annotations

from functools import lru_cache
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from envs.grid import (
    FLOOR,
    GRID_ACTIONS,
    Cell,
    GridCanvas,
    GridEnv,
    Layout,
    Sprite,
    neighbours,
    paint_fire,
    paint_flag,
    paint_passenger,
    paint_sprite,
    paint_taxi,
)
from envs.study import StudyInfo

MAP = """
P..#....G
...#.....
.....F...
.F.......
......#..
##.#..#..
P..#..#.P
"""
"""``#`` wall, ``.`` floor, ``P`` passenger, ``G`` goal, ``F`` fire."""

PASSENGER, GOAL, FIRE = "P", "G", "F"
DELIVERY_REWARD: tuple[float, ...] = (0.0, 1.0, 3.0, 15.0)
"""Reward for reaching the goal with 0, 1, 2 or 3 passengers picked up."""
FIRE_REWARD = -15.0
STEP_REWARD = 0.0
CELL_SIZE = 48


def start_cells(layout: Layout) -> tuple[Cell, ...]:
    """Free cells that are no passenger and not next to a fire or the goal (thesis 5.1.2).

    So the very first step can never end an episode.
    """
    danger = set(layout.cells(FIRE)) | set(layout.cells(GOAL))
    return tuple(
        cell
        for cell in layout.cells(FLOOR)
        if not any(n in danger for n in neighbours(cell, layout.shape))
    )


@lru_cache(maxsize=8)
def _canvas(layout: Layout, cell_size: int) -> tuple[GridCanvas, Sprite, Sprite]:
    """The painted background of ``layout`` and the taxi and passenger sprites, shared."""
    canvas = GridCanvas(layout, cell_size, tints={}, fixtures={FIRE: paint_fire, GOAL: paint_flag})
    return canvas, paint_sprite(paint_taxi, cell_size), paint_sprite(paint_passenger, cell_size)


class Taxi(GridEnv):
    """
    ## Description

    The second grid of the thesis (5.1.2), after Dietterich's taxi domain: a taxi (yellow car)
    should first pick up all three passengers (green smileys) and then drive to the goal (green
    flag), and never drive into one of the two fires. The black fields are walls; driving
    against one does no harm, but the taxi cannot pass. Unlike the original taxi, every move is
    deterministic (random moves would confuse a human trainer) and the start is random. The
    passenger bottom left sits behind walls and can be reached only from its right.

    ```
    P..#....G     #  wall        P  passenger
    ...#.....     .  floor       G  goal
    .....F...                    F  fire
    .F.......
    ......#..
    ##.#..#..
    P..#..#.P
    ```

    Beyond the map's edge is wall too. Passengers are numbered 1 to 3 in reading order: top
    left, bottom left, bottom right.

    ## Action Space

    `Discrete(4)`:

    | Num | Name    | Move             | Advice key |
    |-----|---------|------------------|------------|
    | 0   | `up`    | one row up       | ArrowUp    |
    | 1   | `right` | one column right | ArrowRight |
    | 2   | `down`  | one row down     | ArrowDown  |
    | 3   | `left`  | one column left  | ArrowLeft  |

    A participant may also veto the planned step (the thesis's study used the space bar).

    ## Observation Space

    `MultiDiscrete([7, 9, 2, 2, 2])`: `np.array([row, col, picked1, picked2, picked3])`, int64;
    `picked_i` is 1 once passenger i is in the taxi.

    ## Rewards

    - Reaching the goal: 0, 1, 3 or 15 with 0, 1, 2 or 3 passengers picked up.
    - Entering a fire: -15.
    - Every other step: 0.

    ## Starting State

    Uniformly at random one of the free cells that are no passenger and not next (4-
    neighbourhood) to a fire or the goal; no passenger picked up.
    `reset(options={"cell": (row, col), "picked": (1, 0, 0)})` starts on any free cell instead
    (a cell with a passenger only if that passenger counts as picked).

    ## Episode End

    1. Termination: the taxi reaches the goal or enters a fire.
    2. Truncation: 200 steps.

    `info` holds `"picked"` (passengers in the taxi), `"fire"` (True once a fire is entered) and
    `"delivered"` (passengers brought to the goal); at an episode's end `info["success"]` is
    True exactly when all three were delivered.

    ## Rendering

    48-pixel cells: white floor, black walls, fires, the flag, the passengers not yet picked up
    and the taxi. `planned_overlay(action)` puts four arrows around the taxi, the planned one lit.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 1}

    study: ClassVar[StudyInfo] = StudyInfo(
        name="taxi",
        env_id="coachable/Taxi-v0",
        title={"en": "Taxi", "de": "Taxi"},
        actions=GRID_ACTIONS,
        step_wait_ms=1200,
        step_wait_variants_ms=(800,),
        max_steps=200,
        interaction_limit=20,
        has_success=True,
        veto=True,
    )

    def __init__(
        self,
        render_mode: str | None = None,
        layout: str = MAP,
        cell_size: int = CELL_SIZE,
        max_steps: int | None = None,
    ) -> None:
        super().__init__(render_mode, layout, cell_size, max_steps)
        self.passengers: tuple[Cell, ...] = self.layout.cells(PASSENGER)
        self.goal: Cell = self.layout.cell(GOAL)
        self.fires: frozenset[Cell] = frozenset(self.layout.cells(FIRE))
        self.start_cells: tuple[Cell, ...] = start_cells(self.layout)
        if not self.start_cells:
            raise ValueError("the layout leaves no start cell away from the fires and the goal")
        rows, cols = self.layout.shape
        self.observation_space = spaces.MultiDiscrete([rows, cols] + [2] * len(self.passengers))
        self.taxi: Cell = self.start_cells[0]
        self.picked: list[bool] = [False] * len(self.passengers)
        self.elapsed_steps = 0

    def _observation(self) -> np.ndarray:
        return np.array([*self.taxi, *self.picked], dtype=np.int64)

    def _info(self, delivered: int = 0, fire: bool = False) -> dict[str, Any]:
        return {"picked": sum(self.picked), "fire": fire, "delivered": delivered}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Put the taxi on a random start cell, empty (or as ``options`` say); steps restart."""
        super().reset(seed=seed)
        options = options or {}
        picked = [bool(p) for p in options.get("picked", [False] * len(self.passengers))]
        if len(picked) != len(self.passengers):
            raise ValueError(f"picked needs {len(self.passengers)} flags, got {len(picked)}")
        cell = options.get("cell")
        if cell is None:
            self.taxi = self.start_cells[int(self.np_random.integers(len(self.start_cells)))]
        else:
            cell = (int(cell[0]), int(cell[1]))
            rows, cols = self.layout.shape
            if not (0 <= cell[0] < rows and 0 <= cell[1] < cols):
                raise ValueError(f"start cell {cell} lies off the map")
            if self.layout.walls[cell] or cell in self.fires or cell == self.goal:
                raise ValueError(f"start cell {cell} is a wall, a fire or the goal")
            if cell in self.passengers and not picked[self.passengers.index(cell)]:
                raise ValueError(f"start cell {cell} holds a passenger who is not picked up")
            self.taxi = cell
        self.picked = picked
        self.elapsed_steps = 0
        return self._observation(), self._info()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Drive one cell: pick up a passenger there, or end in a fire or at the goal."""
        self.taxi = self.layout.move(self.taxi, int(action))
        self.elapsed_steps += 1
        reward, terminated, fire, delivered = STEP_REWARD, False, False, 0
        if self.taxi in self.fires:
            reward, terminated, fire = FIRE_REWARD, True, True
        elif self.taxi == self.goal:
            delivered = sum(self.picked)
            reward, terminated = DELIVERY_REWARD[delivered], True
        elif self.taxi in self.passengers:
            self.picked[self.passengers.index(self.taxi)] = True
        truncated = not terminated and self.elapsed_steps >= self.max_steps
        info = self._info(delivered, fire)
        if terminated or truncated:
            info["success"] = delivered == len(self.passengers)
        return self._observation(), reward, terminated, truncated, info

    @property
    def position(self) -> Cell:
        """The taxi's cell."""
        return self.taxi

    def render_indexed(self) -> tuple[np.ndarray, bytes]:
        """The current frame as (index image uint8, palette bytes): passengers left, then taxi."""
        canvas, taxi, passenger = _canvas(self.layout, self.cell_size)
        waiting = [
            (passenger, cell)
            for cell, picked in zip(self.passengers, self.picked, strict=True)
            if not picked
        ]
        return canvas.frame([*waiting, (taxi, self.taxi)]), canvas.palette

    def canvas(self) -> GridCanvas:
        """The map's background and palette."""
        return _canvas(self.layout, self.cell_size)[0]
