"""The thesis's Mountain Car oracle (5.1.3): accelerate in the direction the car moves."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

LEFT, NONE, RIGHT = 0, 1, 2
VALLEY_BOTTOM = -math.pi / 6
"""Position of the track's lowest point: sin(3x) is smallest at 3x = -pi/2."""


def direction_of_motion(position: float, velocity: float) -> int:
    """+1 if the car moves (or is about to roll) right, -1 if left.

    At velocity exactly 0 the car is about to roll towards the valley bottom, so left of the
    bottom counts as moving right and right of it as moving left; at the bottom itself (no
    motion at all) it counts as right, towards the flag.
    """
    if velocity != 0:
        return 1 if velocity > 0 else -1
    return -1 if position > VALLEY_BOTTOM else 1


class MountainCarOracle:
    """Advises the direction of motion; feedback +1 for that action, -1 for the other two.

    Not a perfect teacher, as in the thesis: near the flag, with too little momentum, the best
    action can be to turn back, but the oracle keeps pushing in the direction of motion. No
    acceleration is always judged -1 and never advised.
    """

    default_probability: ClassVar[float] = 0.05
    """The thesis's chance per step that the oracle interacts (5.1.3): actions come every 68 ms,
    too fast for a human to judge each one."""

    def advice(self, env: Any, state: Any) -> int:
        """Accelerate in the direction of motion: left (0) or right (2)."""
        position, velocity = (float(v) for v in np.asarray(state)[:2])
        return RIGHT if direction_of_motion(position, velocity) > 0 else LEFT

    def feedback(self, env: Any, state: Any, action: int) -> int:
        """+1 if ``action`` accelerates in the direction of motion, else -1."""
        return 1 if int(action) == self.advice(env, state) else -1
