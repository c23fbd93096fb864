"""Lunar Lander as a study environment (thesis 5.1.4): LunarLander-v3, its view extended upward."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from Box2D.b2 import circleShape
from gymnasium.envs.box2d.lunar_lander import SCALE, VIEWPORT_W
from gymnasium.envs.box2d.lunar_lander import LunarLander as GymLunarLander
from gymnasium.utils import EzPickle
from PIL import Image, ImageDraw

from envs.frames import Painting
from envs.study import ActionInfo, Overlay, StudyInfo

VIEW_W = VIEWPORT_W
VIEW_H = 600
"""Frame height: gymnasium's 400 px at the bottom, 200 px more sky above them."""
FLAG_HEIGHT = 50
PARTICLE_RADIUS = 2
PARTICLE_DECAY = 0.15
"""ttl lost by an engine particle per step (gymnasium loses it per rendered frame)."""
OVERLAY_DISTANCE = 45
"""Pixels from the lander's centre to each overlay arrow: just outside its legs."""

SKY, GROUND, BODY, OUTLINE, FLAG = range(5)
PARTICLE_COLORS = 6
"""A particle lives for six steps: ttl 0.85, 0.70, ... 0.10 after ageing, one colour each."""


def _particle_color(ttl: float) -> tuple[int, int, int]:
    """Gymnasium's engine particle colour at ``ttl``, clipped to 8 bits as pygame shows it."""
    r = min(255, int(max(0.2, 0.15 + ttl) * 255))
    g = min(255, int(max(0.2, 0.5 * ttl) * 255))
    return r, g, g


_PARTICLE_TTLS = [1.0 - PARTICLE_DECAY * (i + 1) for i in range(PARTICLE_COLORS)]
PALETTE = bytes(
    [0, 0, 0, 255, 255, 255, 128, 102, 230, 77, 77, 128, 204, 204, 0]
    + [c for ttl in _PARTICLE_TTLS for c in _particle_color(ttl)]
)
"""Sky, ground, lander body, lander outline, flag, then the particle colours from young to old."""


class LunarLander(Painting, GymLunarLander):
    """
    ## Description

    Gymnasium's LunarLander-v3 with discrete actions, as in the thesis's studies: the lander must
    come to rest on the moon, best on the pad between the two flags, fast and with little fuel.
    Physics, rewards, reset distribution and episode ends are LunarLander-v3's; the 1000-step
    limit is enforced by the env itself. The view is extended upward (600×600 instead of 600×400,
    gymnasium's picture at the bottom) because the lander starts at the top of gymnasium's view
    and often rises above it.

    ## Action Space

    | Num | Name           | Gymnasium's name              | Drives the lander        | Key        |
    |-----|----------------|-------------------------------|--------------------------|------------|
    | 0   | `none`         | do nothing                    | down (it falls)          | ArrowDown  |
    | 1   | `left_engine`  | fire left orientation engine  | left, tips anticlockwise | ArrowLeft  |
    | 2   | `main_engine`  | fire main engine              | up along its axis        | ArrowUp    |
    | 3   | `right_engine` | fire right orientation engine | right, tips clockwise    | ArrowRight |

    Gymnasium's "left orientation engine" fires from the right side of the lander: its impulse
    pushes the lander left and tips its top to the left, so the main engine then also drives it
    left. ArrowLeft therefore means action 1, which is what a participant expects of it.

    ## Observation Space

    `ndarray` of shape `(8,)`: position x, y, velocity x, y, angle, angular velocity and two leg
    contact flags, as in LunarLander-v3.

    ## Rewards

    LunarLander-v3's shaped reward: closer to the pad, slower and more upright is better, +10 per
    leg on the ground, -0.3 per main-engine step, -0.03 per side-engine step, and -100 for a
    crash or leaving the view sideways, +100 for coming to rest.

    ## Episode End

    1. Termination: the body touches the moon (crash), the lander leaves the view sideways
       (`|x| >= 1`), or it comes to rest (Box2D puts it to sleep).
    2. Truncation: 1000 steps.

    `info["success"]` is True when the episode ended with the lander at rest, not crashed and
    within the view (the thesis's "comes to rest without a crash").

    ## Rendering

    `render_indexed()` draws sky, terrain and flags once per episode into a palette image and
    per frame only the engine particles, the lander and its legs; no pygame window is opened.
    Engine particles exist only with ``render_mode="rgb_array"`` (as in gymnasium, they are
    decoration and do not touch the lander). `planned_overlay` draws four arrows around the
    lander pointing where the planned action drives it: down (engines off, it falls), left,
    up (main engine) and right.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": round(1000 / 63),
    }

    palette: ClassVar[bytes] = PALETTE
    study: ClassVar[StudyInfo] = StudyInfo(
        name="lunar_lander",
        env_id="coachable/LunarLander-v0",
        title={"en": "Lunar Lander", "de": "Mondlandefähre"},
        actions=(
            ActionInfo(
                "none",
                {"en": "Engines off", "de": "Triebwerke aus"},
                "↓",
                "arrow-down",
                ("ArrowDown",),
                noop=True,
            ),
            ActionInfo(
                "left_engine",
                {"en": "Steer left", "de": "Nach links steuern"},
                "←",
                "arrow-left",
                ("ArrowLeft",),
            ),
            ActionInfo(
                "main_engine",
                {"en": "Main engine", "de": "Haupttriebwerk"},
                "↑",
                "arrow-up",
                ("ArrowUp",),
            ),
            ActionInfo(
                "right_engine",
                {"en": "Steer right", "de": "Nach rechts steuern"},
                "→",
                "arrow-right",
                ("ArrowRight",),
            ),
        ),
        step_wait_ms=63,
        max_steps=1000,
        has_success=True,
    )

    OVERLAY_SLOTS: ClassVar[tuple[str, ...]] = ("down", "left", "up", "right")
    """Arrow direction per action index: where the action drives the lander."""

    def __init__(self, render_mode: str | None = None, max_steps: int | None = None) -> None:
        super().__init__(render_mode=render_mode, continuous=False)
        EzPickle.__init__(self, render_mode, max_steps)
        self.max_steps = self.study.max_steps if max_steps is None else max_steps
        self.elapsed_steps = 0
        self._forget_background()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode as LunarLander-v3 does; new terrain, the step count restarts."""
        obs, info = super().reset(seed=seed, options=options)
        self.elapsed_steps = 0
        self._forget_background()
        return obs, {**info, "success": False}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One LunarLander-v3 step, truncated after ``max_steps`` steps."""
        obs, reward, terminated, _, info = super().step(action)
        # Age the particles per step, not per frame, so drawing a frame twice changes nothing.
        for particle in self.particles:
            particle.ttl -= PARTICLE_DECAY
        self._clean_particles(False)
        self.elapsed_steps += 1
        truncated = self.elapsed_steps >= self.max_steps
        success = terminated and self.landed()
        return obs, reward, terminated, truncated, {**info, "success": success}

    def landed(self) -> bool:
        """True when the lander is at rest, not crashed and within the view."""
        x = (self.lander.position.x - VIEWPORT_W / SCALE / 2) / (VIEWPORT_W / SCALE / 2)
        return not self.lander.awake and not self.game_over and abs(x) < 1.0

    def lander_pixel(self) -> tuple[float, float]:
        """The lander's centre in frame pixels (x right, y down); y < 0 above the frame."""
        position = self.lander.position
        return position.x * SCALE, VIEW_H - 1 - position.y * SCALE

    def planned_overlay(self, action: int | None) -> Overlay:
        """Four arrows around the lander (down, left, up, right), the planned action's lit.

        The anchor is kept inside the frame so the arrows stay visible when the lander has risen
        above the top.
        """
        x, y = self.lander_pixel()
        margin = OVERLAY_DISTANCE + OVERLAY_DISTANCE // 3 + 1
        return Overlay(
            kind="arrows",
            x=int(np.clip(round(x), margin, VIEW_W - 1 - margin)),
            y=int(np.clip(round(y), margin, VIEW_H - 1 - margin)),
            size=OVERLAY_DISTANCE,
            slots=self.OVERLAY_SLOTS,
            lit=action,
        )

    def _to_frame(self, x: float, y: float) -> tuple[float, float]:
        """World coordinates (scaled to pixels, y up) to frame pixels (y down)."""
        return x, VIEW_H - 1 - y

    def draw_background(self) -> Image.Image:
        """Sky, the moon's surface and the two flags as a palette image."""
        image = Image.new("P", (VIEW_W, VIEW_H), SKY)
        draw = ImageDraw.Draw(image)
        # Gymnasium paints the sky above each terrain chunk; below it is the moon.
        for p1, p2, _, _ in self.sky_polys:
            ground = [(p1[0], p1[1]), (p2[0], p2[1]), (p2[0], 0.0), (p1[0], 0.0)]
            draw.polygon([self._to_frame(x * SCALE, y * SCALE) for x, y in ground], fill=GROUND)
        flags = Image.new("P", (VIEW_W, VIEW_H), 255)
        flag_draw = ImageDraw.Draw(flags)
        for helipad_x in (self.helipad_x1, self.helipad_x2):
            x = helipad_x * SCALE
            y1 = self.helipad_y * SCALE
            y2 = y1 + FLAG_HEIGHT
            flag_draw.line([self._to_frame(x, y1), self._to_frame(x, y2)], fill=GROUND)
            triangle = [(x, y2), (x, y2 - 10), (x + 25, y2 - 5)]
            flag_draw.polygon([self._to_frame(px, py) for px, py in triangle], fill=FLAG)
        flag_index = np.asarray(flags)
        mask = flag_index != 255
        index = np.array(image)
        index[mask] = flag_index[mask]
        # Gymnasium draws the flags over the lander; keep them to paste back each frame.
        rows, cols = np.nonzero(mask)
        self._flag_box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
        self._flag_pixels = flag_index[self._flag_box]
        background = Image.fromarray(index)
        background.putpalette(PALETTE)
        return background

    @property
    def can_render(self) -> bool:
        """After the first reset."""
        return self.lander is not None

    def draw_moving(self, draw: ImageDraw.ImageDraw) -> None:
        """The engines' particles, the lander and its legs."""
        r = PARTICLE_RADIUS
        for particle in self.particles:
            age = min(PARTICLE_COLORS - 1, max(0, round((1.0 - particle.ttl) / PARTICLE_DECAY) - 1))
            x, y = self._to_frame(*(particle.position * SCALE))
            draw.ellipse((x - r, y - r, x + r, y + r), fill=FLAG + 1 + age)
        for body in self.drawlist:
            for fixture in body.fixtures:
                if isinstance(fixture.shape, circleShape):
                    continue
                transform = body.transform
                path = [self._to_frame(*(transform * v * SCALE)) for v in fixture.shape.vertices]
                draw.polygon(path, fill=BODY, outline=OUTLINE)
