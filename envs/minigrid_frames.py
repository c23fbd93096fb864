"""MiniGrid's frames drawn again only where a tile changed, pixel for pixel MiniGrid's own.

MiniGrid's ``render()`` builds every frame anew: it cuts the agent's view out of the grid and
turns it four ways to find the cells the agent sees, then looks up each cell's tile in
``Grid.render_tile``'s cache and copies it into a fresh image. Between two frames of an
episode only a few tiles differ (where the agent was and is, the cells whose highlight
changed, a door opened, a key picked up). ``MiniGridFrames`` keeps the last frame and what
each tile showed (the cell's ``encode()``, the agent's direction if it stands there, the
highlight) and copies in again only the tiles whose key changed, taken from MiniGrid's own
``Grid.render_tile`` and its cache, so the pixels are MiniGrid's. The cells the agent sees
follow ``gen_obs_grid`` and ``Grid.process_vis`` cell for cell, read straight from the grid
instead of from a turned copy of it.

``minigrid_frames`` gives one only for an env it recognises: a ``MiniGridEnv`` rendering
``rgb_array`` through gymnasium's own wrappers, none of whose rendering or view methods a
subclass overrides. A frame it does not recognise (the agent's point of view, a grid class
that renders otherwise) is ``env.render()``'s; a new grid size or tile size starts again
from ``env.render()``.
"""

from __future__ import annotations

import inspect
import sys
from typing import Any

import gymnasium as gym
import numpy as np

_ENV_METHODS = (
    "render",
    "get_frame",
    "get_full_render",
    "gen_obs_grid",
    "get_view_exts",
    "dir_vec",
    "right_vec",
)
"""What MiniGrid's frame and the cells the agent sees come from; a subclass that overrides any
of them renders with ``env.render()``."""
_GRID_METHODS = ("render", "render_tile", "slice", "rotate_left", "process_vis")
_WRAPPERS = ("TimeLimit", "OrderEnforcing", "PassiveEnvChecker")
"""The wrappers ``gymnasium.make`` adds, none of which changes an ``rgb_array`` frame."""


def _own(cls: type, base: type, names: tuple[str, ...]) -> bool:
    """Whether ``cls`` takes each of ``names`` from ``base`` unchanged."""
    static = inspect.getattr_static
    return all(static(cls, name) is static(base, name) for name in names)


def minigrid_frames(env: gym.Env) -> MiniGridFrames | None:
    """The incremental renderer of ``env`` (as ``gymnasium.make`` built it), or None when it
    is not a MiniGrid env rendered as MiniGrid renders (everything else renders itself)."""
    module = sys.modules.get("minigrid.minigrid_env")
    if module is None:  # minigrid not imported: no env can be one of its
        return None
    unwrapped = env.unwrapped
    if not isinstance(unwrapped, module.MiniGridEnv) or env.render_mode != "rgb_array":
        return None
    if not _own(type(unwrapped), module.MiniGridEnv, _ENV_METHODS):
        return None
    layer = env
    while layer is not unwrapped:
        if not isinstance(layer, gym.Wrapper) or type(layer).__name__ not in _WRAPPERS:
            return None
        if type(layer).__module__.split(".")[0] != "gymnasium":
            return None
        layer = layer.env
    return MiniGridFrames(env)


class MiniGridFrames:
    """The frames of one MiniGrid env, each made from the last by copying in changed tiles."""

    def __init__(self, env: gym.Env) -> None:
        self.env = env
        """The env as made (its ``render()`` is the fallback)."""
        self.unwrapped: Any = env.unwrapped
        self._grid_class = sys.modules["minigrid.core.grid"].Grid
        self._renders_as_grid: dict[type, bool] = {}
        """Per grid class: whether it renders as MiniGrid's ``Grid`` does."""
        self._frame: np.ndarray | None = None
        self._layout: tuple[int, int, int] | None = None
        """Width and height in cells and tile size of the kept frame."""
        self._shown: list[tuple[Any, bool]] = []
        """Each cell's tile in the kept frame, row after row: its ``encode()``, its highlight."""
        self._agent: tuple[int, int] | None = None
        """The cell (its index) and direction of the agent in the kept frame."""
        self._views: dict[tuple[int, ...], list[int]] = {}
        """Per agent cell, direction and view size: the grid cell of each cell of the view."""
        self.drawn = 0
        """Tiles copied into kept frames so far (the others stayed)."""

    def render(self) -> np.ndarray:
        """The env's current frame, as ``env.render()`` gives it."""
        env = self.unwrapped
        grid = env.grid
        kind = type(grid)
        if kind not in self._renders_as_grid:
            self._renders_as_grid[kind] = _own(kind, self._grid_class, _GRID_METHODS)
        if env.agent_pov or not self._renders_as_grid[kind]:
            self._frame = None
            return self.env.render()
        layout = (grid.width, grid.height, env.tile_size)
        if self._frame is None or layout != self._layout:
            frame = self.env.render()  # also raises the wrappers' errors (render before reset)
            self._frame, self._layout = frame.copy(), layout
            self._shown, self._agent = self._tiles()
            return frame
        shown, agent = self._tiles()
        old = self._shown
        changed = set() if shown == old else {k for k in range(len(shown)) if shown[k] != old[k]}
        if agent != self._agent:
            changed.update(a[0] for a in (agent, self._agent) if a is not None)
        tile, width, frame, cells = env.tile_size, grid.width, self._frame, grid.grid
        for k in changed:
            j, i = divmod(k, width)
            frame[j * tile : (j + 1) * tile, i * tile : (i + 1) * tile] = (
                self._grid_class.render_tile(
                    cells[k],
                    agent_dir=agent[1] if agent is not None and agent[0] == k else None,
                    highlight=shown[k][1],
                    tile_size=tile,
                )
            )
        self.drawn += len(changed)
        self._shown, self._agent = shown, agent
        return frame.copy()

    def _tiles(self) -> tuple[list[tuple[Any, bool]], tuple[int, int] | None]:
        """What each cell's tile shows (its ``encode()``, its highlight; row after row, as
        ``grid.grid``), and the agent's cell and direction (None: outside the grid)."""
        env = self.unwrapped
        grid = env.grid
        cells, width, height = grid.grid, grid.width, grid.height
        x, y = (int(v) for v in env.agent_pos)
        inside = 0 <= x < width and 0 <= y < height
        agent = (y * width + x, int(env.agent_dir)) if inside else None
        encodes = [None if cell is None else cell.encode() for cell in cells]
        lit = self._highlight(x, y) if env.highlight else [False] * len(cells)
        return list(zip(encodes, lit, strict=True)), agent

    def _view(self, x: int, y: int) -> list[int]:
        """The grid cell (index, -1 outside the grid) of each cell (i, j) of the agent's view
        at ``i * size + j``: i across, j from the far row (0) to the agent's (size - 1), as
        ``gen_obs_grid``'s turned slice holds them (``get_full_render``'s mapping back)."""
        env = self.unwrapped
        width, height, size = env.grid.width, env.grid.height, env.agent_view_size
        key = (x, y, int(env.agent_dir), size, width, height)
        view = self._views.get(key)
        if view is None:
            fx, fy = (int(v) for v in env.dir_vec)
            rx, ry = -fy, fx
            left = x + fx * (size - 1) - rx * (size // 2)
            top = y + fy * (size - 1) - ry * (size // 2)
            view = [-1] * (size * size)
            for i in range(size):
                for j in range(size):
                    cx, cy = left - fx * j + rx * i, top - fy * j + ry * i
                    if 0 <= cx < width and 0 <= cy < height:
                        view[i * size + j] = cy * width + cx
            if len(self._views) >= 4096:
                self._views.clear()
            self._views[key] = view
        return view

    def _highlight(self, x: int, y: int) -> list[bool]:
        """Which cells the agent at (x, y) sees (``get_full_render``'s highlight mask, row
        after row): ``Grid.process_vis`` step for step, on the grid's own cells."""
        env = self.unwrapped
        cells, size = env.grid.grid, env.agent_view_size
        view = self._view(x, y)
        lit = [False] * len(cells)
        if env.see_through_walls:
            seen = [True] * len(view)
        else:
            seen = [False] * len(view)
            seen[(size // 2) * size + size - 1] = True

            def clear(v: int) -> bool:
                """Whether the agent sees past view cell ``v`` (beyond the grid: a wall)."""
                k = view[v]
                return k >= 0 and (cells[k] is None or cells[k].see_behind())

            for j in reversed(range(size)):
                for i in range(size - 1):  # spreading right: (i + 1, j), and the row ahead
                    v = i * size + j
                    if seen[v] and clear(v):
                        seen[v + size] = True
                        if j > 0:
                            seen[v + size - 1] = seen[v - 1] = True
                for i in reversed(range(1, size)):  # spreading left: (i - 1, j)
                    v = i * size + j
                    if seen[v] and clear(v):
                        seen[v - size] = True
                        if j > 0:
                            seen[v - size - 1] = seen[v - 1] = True
        for v, k in enumerate(view):
            if seen[v] and k >= 0:
                lit[k] = True
        return lit
