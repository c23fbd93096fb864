"""What the two grid environments share: ASCII layouts, moves, distances, planning and painting.

A layout is an ASCII map: ``#`` is a wall, ``.`` free floor, and every other character marks the
cells of some fixture (a goal, a fire, the start area). Both grids move deterministically in the
four directions; a move into a wall or off the map leaves the agent where it is. The oracles plan
on the same layout with breadth-first distances and value iteration.

Frames are palette index images: the static background (floor, walls, fixtures) is painted once,
and each frame copies it and stamps the moving sprites onto it with numpy slicing.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from PIL import Image, ImageDraw

from envs.frames import rgb_from_indexed
from envs.study import ActionInfo, Overlay, StudyInfo

Cell = tuple[int, int]
"""(row, col), row 0 at the top."""

WALL = "#"
FLOOR = "."

UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
MOVES: tuple[Cell, ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
"""Row and column offset of each action, in action order."""

ARROW_SLOTS = ("up", "right", "down", "left")

GRID_ACTIONS: tuple[ActionInfo, ...] = (
    ActionInfo("up", {"en": "Up", "de": "Hoch"}, "↑", "arrow-up", ("ArrowUp",)),
    ActionInfo("right", {"en": "Right", "de": "Rechts"}, "→", "arrow-right", ("ArrowRight",)),
    ActionInfo("down", {"en": "Down", "de": "Runter"}, "↓", "arrow-down", ("ArrowDown",)),
    ActionInfo("left", {"en": "Left", "de": "Links"}, "←", "arrow-left", ("ArrowLeft",)),
)
"""The four moves as buttons and keys, in action order (up, right, down, left)."""


# -- layouts and moves --------------------------------------------------------------------------


@dataclass(frozen=True)
class Layout:
    """A grid parsed from an ASCII map: which cells are walls and where each marker lies."""

    text: str
    """The map, one line per row, as given (leading and trailing blank lines removed)."""

    @classmethod
    def parse(cls, text: str) -> Layout:
        """The layout of ``text``; every row must have the same length."""
        lines = [line.strip() for line in text.strip().splitlines()]
        if not lines or any(len(line) != len(lines[0]) for line in lines):
            raise ValueError("a layout needs at least one row and rows of equal length")
        return cls("\n".join(lines))

    @cached_property
    def chars(self) -> np.ndarray:
        """The map as an array of single characters, shape (rows, cols)."""
        return np.array([list(line) for line in self.text.splitlines()])

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self.chars.shape

    @cached_property
    def walls(self) -> np.ndarray:
        """True where a wall stands."""
        return self.chars == WALL

    def cells(self, marker: str) -> tuple[Cell, ...]:
        """The cells marked ``marker``, in reading order (row by row, left to right)."""
        return tuple((int(r), int(c)) for r, c in np.argwhere(self.chars == marker))

    def cell(self, marker: str) -> Cell:
        """The one cell marked ``marker``; ValueError unless there is exactly one."""
        cells = self.cells(marker)
        if len(cells) != 1:
            raise ValueError(f"expected one {marker!r} in the layout, found {len(cells)}")
        return cells[0]

    def mask(self, markers: Iterable[str]) -> np.ndarray:
        """True on every cell marked with one of ``markers``."""
        return np.isin(self.chars, list(markers))

    def move(self, cell: Cell, action: int) -> Cell:
        """Where ``action`` leads from ``cell``: one step, or no step into a wall or off the map."""
        return step_cell(self.walls, cell, action)


def step_cell(blocked: np.ndarray, cell: Cell, action: int) -> Cell:
    """One step from ``cell`` towards ``action``; a blocked or outside target keeps ``cell``."""
    dr, dc = MOVES[action]
    r, c = cell[0] + dr, cell[1] + dc
    rows, cols = blocked.shape
    if 0 <= r < rows and 0 <= c < cols and not blocked[r, c]:
        return r, c
    return cell


def neighbours(cell: Cell, shape: tuple[int, int]) -> list[Cell]:
    """The cells next to ``cell`` (4-neighbourhood) that lie on the map."""
    rows, cols = shape
    r, c = cell
    return [(r + dr, c + dc) for dr, dc in MOVES if 0 <= r + dr < rows and 0 <= c + dc < cols]


def bfs_distances(blocked: np.ndarray, sources: Iterable[Cell]) -> np.ndarray:
    """Steps from every cell to the nearest source, never through a blocked cell (inf: no way).

    Moves are symmetric, so searching outward from the sources gives the distance to them. A
    source counts as reached even where ``blocked`` is True (a goal the search must not cross).
    """
    distances = np.full(blocked.shape, np.inf)
    queue: deque[Cell] = deque()
    for source in sources:
        distances[source] = 0.0
        queue.append(source)
    while queue:
        cell = queue.popleft()
        for nxt in neighbours(cell, blocked.shape):
            if not blocked[nxt] and distances[nxt] == np.inf:
                distances[nxt] = distances[cell] + 1.0
                queue.append(nxt)
    return distances


# -- planning -----------------------------------------------------------------------------------


def value_iteration(
    next_state: np.ndarray,
    reward: np.ndarray,
    terminal: np.ndarray,
    gamma: float,
    tol: float = 1e-9,
    max_iterations: int = 100_000,
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal values and policy of a deterministic MDP given as (states × actions) tables.

    ``next_state[s, a]`` is where action ``a`` leads, ``reward[s, a]`` what it pays and
    ``terminal[s, a]`` whether it ends the episode. Bellman optimality backups
    ``Q(s, a) = r(s, a) + gamma * V(s')`` run until no value moves by more than ``tol``; the
    policy takes the first action (in action order) whose value is within ``tol`` of the best,
    so ties are broken the same way every time.
    """
    values = np.zeros(next_state.shape[0])
    continues = ~terminal
    for _ in range(max_iterations):
        q = reward + gamma * np.where(continues, values[next_state], 0.0)
        new_values = q.max(axis=1)
        if np.max(np.abs(new_values - values)) <= tol:
            policy = np.argmax(q >= new_values[:, None] - tol, axis=1)
            return new_values, policy
        values = new_values
    raise ValueError(
        f"value iteration did not converge in {max_iterations} sweeps; with gamma = 1 every "
        "state must be able to reach a terminal transition"
    )


# -- palette, sprites and the cached background -------------------------------------------------


COLOURS: tuple[tuple[str, tuple[int, int, int]], ...] = (
    ("floor", (255, 255, 255)),
    ("wall", (20, 20, 20)),
    ("grid", (215, 215, 215)),
    ("start", (185, 230, 185)),
    ("ink", (35, 35, 35)),
    ("yellow", (250, 212, 40)),
    ("gold", (240, 186, 30)),
    ("gold_dark", (170, 120, 10)),
    ("wood", (150, 95, 45)),
    ("wood_dark", (95, 58, 25)),
    ("green", (70, 180, 70)),
    ("green_dark", (30, 115, 40)),
    ("red", (215, 45, 30)),
    ("orange", (250, 140, 25)),
    ("flame", (255, 225, 90)),
    ("steel", (110, 110, 115)),
    ("glass", (170, 212, 240)),
)
"""The palette of both grids: name and RGB, in index order."""

PALETTE_INDEX: dict[str, int] = {name: i for i, (name, _) in enumerate(COLOURS)}
PALETTE: bytes = bytes(v for _, rgb in COLOURS for v in rgb)

TRANSPARENT = 255
"""Index that marks uncovered sprite pixels while painting; never a palette entry."""


@dataclass(frozen=True)
class Sprite:
    """A small palette image and the pixels it covers, stamped onto frames as it is."""

    pixels: np.ndarray
    mask: np.ndarray


Painter = Callable[[ImageDraw.ImageDraw, int, Mapping[str, int]], None]
"""Draws one picture into a square of the given side with palette indices by colour name."""


def paint_sprite(painter: Painter, size: int) -> Sprite:
    """Run ``painter`` once on a transparent ``size``×``size`` square and keep the result."""
    image = Image.new("L", (size, size), TRANSPARENT)
    painter(ImageDraw.Draw(image), size, PALETTE_INDEX)
    pixels = np.asarray(image, dtype=np.uint8).copy()
    mask = pixels != TRANSPARENT
    pixels.flags.writeable = False
    mask.flags.writeable = False
    return Sprite(pixels, mask)


def _box(size: int, margin: float) -> tuple[float, float, float, float]:
    """The square ``margin`` (a fraction of ``size``) inside the sprite's edges."""
    m = size * margin
    return (m, m, size - 1 - m, size - 1 - m)


def _face(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int], fill: str) -> None:
    """A round smiley face in colour ``fill``: outline, two eyes and a smile."""
    s = size
    draw.ellipse(_box(s, 0.18), fill=ink[fill], outline=ink["ink"], width=max(1, s // 24))
    eye = s * 0.06
    for ex in (0.37, 0.63):
        draw.ellipse((s * ex - eye, s * 0.4 - eye, s * ex + eye, s * 0.4 + eye), fill=ink["ink"])
    smile = (s * 0.3, s * 0.32, s * 0.7, s * 0.7)
    draw.arc(smile, start=25, end=155, fill=ink["ink"], width=max(1, s // 16))


def paint_smiley(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """The gridworld agent: a yellow smiley."""
    _face(draw, size, ink, "yellow")


def paint_passenger(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """A taxi passenger: a green smiley."""
    _face(draw, size, ink, "green")


def _coin(
    draw: ImageDraw.ImageDraw, box: tuple[float, float, float, float], ink: Mapping[str, int]
) -> None:
    """One gold coin with a darker rim and an inner ring."""
    x0, y0, x1, y1 = box
    draw.ellipse(box, fill=ink["gold"], outline=ink["gold_dark"], width=2)
    inset = (x1 - x0) * 0.25
    draw.ellipse((x0 + inset, y0 + inset, x1 - inset, y1 - inset), outline=ink["gold_dark"])


def paint_coin(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """The smallest goal: a single coin."""
    _coin(draw, _box(size, 0.27), ink)


def paint_coins(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """The middle goal: three coins, two below and one on top."""
    d = size * 0.4
    for x, y in ((0.1, 0.5), (0.5, 0.5), (0.3, 0.16)):
        _coin(draw, (size * x, size * y, size * x + d, size * y + d), ink)


def paint_chest(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """The best goal: a wooden treasure chest with a gold band and lock."""
    s = size
    left, right, top, lid, bottom = s * 0.14, s * 0.86, s * 0.22, s * 0.44, s * 0.8
    draw.rounded_rectangle(
        (left, top, right, lid), radius=s * 0.1, fill=ink["wood"], outline=ink["wood_dark"], width=2
    )
    draw.rectangle((left, lid, right, bottom), fill=ink["wood"], outline=ink["wood_dark"], width=2)
    draw.rectangle((left, lid - s * 0.03, right, lid + s * 0.03), fill=ink["gold"])
    draw.rectangle(
        (s * 0.44, s * 0.38, s * 0.56, s * 0.56), fill=ink["gold"], outline=ink["gold_dark"]
    )


def paint_taxi(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """The taxi: a yellow car seen from the side, with windows and two wheels."""
    s = size
    draw.polygon(
        [(s * 0.3, s * 0.46), (s * 0.38, s * 0.27), (s * 0.63, s * 0.27), (s * 0.72, s * 0.46)],
        fill=ink["yellow"],
        outline=ink["ink"],
    )
    draw.rectangle((s * 0.41, s * 0.31, s * 0.5, s * 0.45), fill=ink["glass"])
    draw.rectangle((s * 0.54, s * 0.31, s * 0.64, s * 0.45), fill=ink["glass"])
    draw.rounded_rectangle(
        (s * 0.14, s * 0.45, s * 0.86, s * 0.68),
        radius=s * 0.06,
        fill=ink["yellow"],
        outline=ink["ink"],
    )
    r = s * 0.09
    for wx in (0.3, 0.7):
        draw.ellipse(
            (s * wx - r, s * 0.68 - r, s * wx + r, s * 0.68 + r),
            fill=ink["ink"],
            outline=ink["steel"],
        )


def paint_fire(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """A fire (the taxi's holes): a red flame around an orange and a yellow core."""
    s = size

    def flame(scale: float, colour: str) -> None:
        cx, base = s * 0.5, s * 0.86
        w, h = s * 0.34 * scale, s * 0.7 * scale
        draw.polygon(
            [
                (cx - w, base - h * 0.3),
                (cx - w * 0.55, base - h * 0.75),
                (cx - w * 0.2, base - h * 0.55),
                (cx, base - h),
                (cx + w * 0.3, base - h * 0.6),
                (cx + w * 0.6, base - h * 0.8),
                (cx + w, base - h * 0.3),
                (cx + w * 0.6, base),
                (cx - w * 0.6, base),
            ],
            fill=ink[colour],
        )

    flame(1.0, "red")
    flame(0.7, "orange")
    flame(0.4, "flame")


def paint_flag(draw: ImageDraw.ImageDraw, size: int, ink: Mapping[str, int]) -> None:
    """The taxi's goal: a green flag on a pole."""
    s = size
    draw.rectangle((s * 0.28, s * 0.14, s * 0.32, s * 0.86), fill=ink["steel"])
    draw.rectangle((s * 0.18, s * 0.82, s * 0.44, s * 0.88), fill=ink["steel"])
    draw.polygon(
        [(s * 0.32, s * 0.16), (s * 0.82, s * 0.3), (s * 0.32, s * 0.46)],
        fill=ink["green"],
        outline=ink["green_dark"],
    )


class GridCanvas:
    """The painted background of one layout, onto which each frame stamps the moving sprites."""

    def __init__(
        self,
        layout: Layout,
        cell_size: int,
        tints: Mapping[str, str],
        fixtures: Mapping[str, Painter],
    ) -> None:
        self.layout = layout
        self.cell_size = cell_size
        self.background = self._paint(tints, fixtures)
        self.background.flags.writeable = False

    def _paint(self, tints: Mapping[str, str], fixtures: Mapping[str, Painter]) -> np.ndarray:
        """Floor with grid lines, tinted areas, walls, then each fixture's sprite on its cells."""
        rows, cols = self.layout.shape
        s = self.cell_size
        index = np.full((rows * s, cols * s), PALETTE_INDEX["floor"], dtype=np.uint8)
        for marker, colour in tints.items():
            for r, c in self.layout.cells(marker):
                index[r * s : (r + 1) * s, c * s : (c + 1) * s] = PALETTE_INDEX[colour]
        index[::s, :] = PALETTE_INDEX["grid"]
        index[:, ::s] = PALETTE_INDEX["grid"]
        index[-1, :] = PALETTE_INDEX["grid"]
        index[:, -1] = PALETTE_INDEX["grid"]
        for r, c in zip(*np.nonzero(self.layout.walls), strict=True):
            index[r * s : (r + 1) * s, c * s : (c + 1) * s] = PALETTE_INDEX["wall"]
        for marker, painter in fixtures.items():
            sprite = paint_sprite(painter, s)
            for cell in self.layout.cells(marker):
                self.stamp(index, sprite, cell)
        return index

    @property
    def palette(self) -> bytes:
        """The palette of every frame, 3 bytes per colour."""
        return PALETTE

    def stamp(self, index: np.ndarray, sprite: Sprite, cell: Cell) -> None:
        """Draw ``sprite`` into the index image ``index`` over ``cell``, in place."""
        s = self.cell_size
        r, c = cell
        region = index[
            r * s : r * s + sprite.pixels.shape[0], c * s : c * s + sprite.pixels.shape[1]
        ]
        np.copyto(region, sprite.pixels, where=sprite.mask)

    def frame(self, sprites: Iterable[tuple[Sprite, Cell]]) -> np.ndarray:
        """A copy of the background with each (sprite, cell) stamped on it, later ones on top."""
        index = self.background.copy()
        for sprite, cell in sprites:
            self.stamp(index, sprite, cell)
        return index

    def rgb(self, index: np.ndarray) -> np.ndarray:
        """The RGB image (H×W×3 uint8) of an index image of this canvas."""
        return rgb_from_indexed(index, PALETTE)


def arrow_overlay(cell: Cell, cell_size: int, action: int | None) -> Overlay:
    """Four arrows around the agent in ``cell``, 0.4 cell from its centre, ``action`` lit."""
    s = cell_size
    return Overlay(
        kind="arrows",
        x=cell[1] * s + s // 2,
        y=cell[0] * s + s // 2,
        size=round(0.4 * s),
        slots=ARROW_SLOTS,
        lit=None if action is None else int(action),
    )


class GridEnv(gym.Env[np.ndarray, np.int64]):
    """What the grid envs share: a layout, the four moves, a step budget, arrows around the mover.

    A subclass gives the cell the arrows surround (the property ``position``) and how its frame
    is drawn (``canvas()``, the background, and ``render_indexed()``).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 1}
    study: ClassVar[StudyInfo]

    def __init__(
        self, render_mode: str | None, layout: str, cell_size: int, max_steps: int | None
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.layout = Layout.parse(layout)
        self.cell_size = cell_size
        self.max_steps = self.study.max_steps if max_steps is None else max_steps
        self.action_space = spaces.Discrete(len(GRID_ACTIONS))

    def planned_overlay(self, action: int | None) -> Overlay:
        """Four arrows around the mover, the one of the planned ``action`` lit."""
        return arrow_overlay(self.position, self.cell_size, action)

    def render(self) -> np.ndarray:
        """The current frame as an RGB array (rows·cell, cols·cell, 3)."""
        return self.canvas().rgb(self.render_indexed()[0])
