"""Mountain Car as a study environment (thesis 5.1.3): MountainCar-v0 with a fast frame."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from gymnasium.envs.classic_control.mountain_car import MountainCarEnv
from PIL import Image, ImageDraw

from envs.frames import Painting
from envs.study import ActionInfo, Overlay, StudyInfo

WIDTH, HEIGHT = 600, 400
CAR_WIDTH, CAR_HEIGHT = 40, 20
CLEARANCE = 10
WHEEL_RADIUS = int(CAR_HEIGHT / 2.5)
FLAG_HEIGHT = 50
OVERLAY_WIDTH = 60
OVERLAY_GAP = 25
"""Pixels from the track under the car down to the centre of the overlay box."""

AA_LEVELS = 8
"""Grey levels of the anti-aliased track: index 0 is white, index AA_LEVELS - 1 is black."""
BLACK = AA_LEVELS - 1
WHEEL = AA_LEVELS
FLAG = AA_LEVELS + 1
_GREYS = [round(255 - 255 * i / (AA_LEVELS - 1)) for i in range(AA_LEVELS)]
PALETTE = bytes([g for grey in _GREYS for g in (grey, grey, grey)] + [128, 128, 128, 204, 204, 0])
"""White to black for the track and car, then the wheels' grey and the flag's yellow."""

SUPERSAMPLE = 4


class MountainCar(Painting, MountainCarEnv):
    """
    ## Description

    Gymnasium's MountainCar-v0 as participants of the thesis's studies saw it: a car in a valley
    must reach the flag on the right hill, and its engine is too weak to drive straight up, so
    it has to swing back and forth to gain momentum. Dynamics, rewards, reset distribution and
    the 200-step limit are MountainCar-v0's; the episode limit is enforced by the env itself.

    ## Action Space

    | Num | Name    | Action                    | Advice key  |
    |-----|---------|---------------------------|-------------|
    | 0   | `left`  | Accelerate to the left    | ArrowLeft   |
    | 1   | `none`  | Don't accelerate          | ArrowDown   |
    | 2   | `right` | Accelerate to the right   | ArrowRight  |

    ArrowDown for "no acceleration" mirrors the dot between the two arrows. Feedback conditions
    use ArrowUp/ArrowDown (and +/-) for good/bad instead; a study never asks for both at once.

    ## Observation Space

    `ndarray` of shape `(2,)`: the car's position in `[-1.2, 0.6]` and velocity in `[-0.07, 0.07]`.

    ## Rewards

    -1 for every step.

    ## Episode End

    1. Termination: the car reaches the flag (position >= 0.5); `info["success"]` is then True.
    2. Truncation: 200 steps.

    ## Rendering

    `render_indexed()` draws a 600×400 palette image with the geometry of gymnasium's picture
    (scale, car, wheels, flag): the track and flag are drawn once, each frame only the car.
    `planned_overlay` places a three-segment box (left, none, right) under the car.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": round(1000 / 68),
    }

    palette: ClassVar[bytes] = PALETTE
    study: ClassVar[StudyInfo] = StudyInfo(
        name="mountain_car",
        env_id="coachable/MountainCar-v0",
        title={"en": "Mountain Car", "de": "Mountain Car"},
        actions=(
            ActionInfo("left", {"en": "Left", "de": "Links"}, "←", "arrow-left", ("ArrowLeft",)),
            ActionInfo(
                "none",
                # Soft hyphens: the word wraps inside a button a third of the panel wide.
                {"en": "No acceleration", "de": "Nicht be\u00adschleu\u00adnigen"},
                "•",
                "dot",
                ("ArrowDown",),
                noop=True,
            ),
            ActionInfo(
                "right", {"en": "Right", "de": "Rechts"}, "→", "arrow-right", ("ArrowRight",)
            ),
        ),
        step_wait_ms=68,
        max_steps=200,
        has_success=True,
    )

    def __init__(self, render_mode: str | None = None, max_steps: int | None = None) -> None:
        super().__init__(render_mode=render_mode)
        self.max_steps = self.study.max_steps if max_steps is None else max_steps
        self.elapsed_steps = 0
        self.scale = WIDTH / (self.max_position - self.min_position)
        self._forget_background()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode as MountainCar-v0 does; the step count restarts."""
        obs, info = super().reset(seed=seed, options=options)
        self.elapsed_steps = 0
        return obs, {**info, "success": False}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One MountainCar-v0 step, truncated after ``max_steps`` steps."""
        obs, reward, terminated, _, info = super().step(action)
        self.elapsed_steps += 1
        truncated = self.elapsed_steps >= self.max_steps
        return obs, reward, terminated, truncated, {**info, "success": terminated}

    def car_pixel(self) -> tuple[float, float]:
        """Where the car touches the track, in frame pixels (x right, y down)."""
        position = float(self.state[0])
        x = (position - self.min_position) * self.scale
        y = HEIGHT - 1 - self._height(position) * self.scale
        return x, y

    def planned_overlay(self, action: int | None) -> Overlay:
        """A three-segment box (left, none, right) just under the car, ``action`` lit."""
        x, y = self.car_pixel()
        half = OVERLAY_WIDTH // 2
        return Overlay(
            kind="segments",
            x=int(np.clip(round(x), half, WIDTH - 1 - half)),
            y=int(min(round(y) + OVERLAY_GAP, HEIGHT - 10)),
            size=OVERLAY_WIDTH,
            slots=("left", "none", "right"),
            lit=action,
        )

    def draw_background(self) -> Image.Image:
        """The track (anti-aliased by supersampling) and the flag as a palette image."""
        xs = np.linspace(self.min_position, self.max_position, 100)
        ys = self._height(xs)
        s = SUPERSAMPLE
        track = Image.new("L", (WIDTH * s, HEIGHT * s), 255)
        # Pixel centres of the 1x image sit at the centre of each s×s block.
        points = [
            (
                (x - self.min_position) * self.scale * s + (s - 1) / 2,
                (HEIGHT - 1 - y * self.scale) * s + (s - 1) / 2,
            )
            for x, y in zip(xs, ys, strict=True)
        ]
        ImageDraw.Draw(track).line(points, fill=0, width=s)
        grey = np.asarray(track.reduce(s), dtype=np.float64)
        index = np.rint((255 - grey) / 255 * (AA_LEVELS - 1)).astype(np.uint8)

        # The flag, drawn in gymnasium's integer pixel coordinates (y up), then flipped.
        flag = Image.new("P", (WIDTH, HEIGHT), 0)
        draw = ImageDraw.Draw(flag)
        fx = int((self.goal_position - self.min_position) * self.scale)
        fy1 = int(self._height(self.goal_position) * self.scale)
        fy2 = fy1 + FLAG_HEIGHT
        row = HEIGHT - 1
        draw.line([(fx, row - fy1), (fx, row - fy2)], fill=BLACK)
        draw.polygon([(fx, row - fy2), (fx, row - fy2 + 10), (fx + 25, row - fy2 + 5)], fill=FLAG)
        flag_index = np.asarray(flag)
        mask = flag_index != 0
        index[mask] = flag_index[mask]
        # Gymnasium draws the flag over the car; keep its pixels to paste back each frame.
        rows, cols = np.nonzero(mask)
        self._flag_box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
        self._flag_pixels = np.where(mask, flag_index, 255)[self._flag_box]

        background = Image.fromarray(index)
        background.putpalette(PALETTE)
        return background

    @property
    def can_render(self) -> bool:
        """After the first reset."""
        return getattr(self, "state", None) is not None

    def draw_moving(self, draw: ImageDraw.ImageDraw) -> None:
        """The car on its track."""
        position = float(self.state[0])
        angle = math.cos(3 * position)
        cos_a, sin_a = math.cos(angle), math.sin(angle)
        base_x = (position - self.min_position) * self.scale
        base_y = CLEARANCE + self._height(position) * self.scale

        def place(cx: float, cy: float) -> tuple[float, float]:
            # Rotate about the car's anchor as pygame's Vector2.rotate_rad does, then flip y.
            x = cx * cos_a - cy * sin_a + base_x
            y = cx * sin_a + cy * cos_a + base_y
            return x, HEIGHT - 1 - y

        half = CAR_WIDTH / 2
        body = [place(-half, 0), place(-half, CAR_HEIGHT), place(half, CAR_HEIGHT), place(half, 0)]
        draw.polygon(body, fill=BLACK)
        for offset in (CAR_WIDTH / 4, -CAR_WIDTH / 4):
            wx = int(offset * cos_a + base_x)
            wy = HEIGHT - 1 - int(offset * sin_a + base_y)
            r = WHEEL_RADIUS
            draw.ellipse((wx - r, wy - r, wx + r, wy + r), fill=WHEEL)
