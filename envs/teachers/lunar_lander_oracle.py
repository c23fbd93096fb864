"""An oracle for Lunar Lander, built on gymnasium's heuristic lander (the thesis had none).

Gymnasium's ``heuristic`` runs two controllers on the observation: one for the angle (lean
towards the pad, damp the rotation) and one for the height (hover at a height proportional to
the distance from the pad, damp the fall). Each asks for a correction when its error leaves a
dead band of 0.05; the discrete heuristic then fires the engine for the more urgent one.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic

NONE, LEFT_ENGINE, MAIN_ENGINE, RIGHT_ENGINE = 0, 1, 2, 3
DEAD_BAND = 0.05
"""Errors of the heuristic's controllers below this need no correction (gymnasium's value)."""

# ``heuristic`` only asks its env whether actions are continuous.
_DISCRETE_ENV = SimpleNamespace(unwrapped=SimpleNamespace(continuous=False))


def controller_errors(state: np.ndarray) -> tuple[float, float]:
    """(angle_todo, hover_todo) of gymnasium's heuristic for the observation ``state``."""
    s = np.asarray(state, dtype=np.float64)
    angle_targ = float(np.clip(s[0] * 0.5 + s[2] * 1.0, -0.4, 0.4))
    hover_targ = 0.55 * abs(s[0])
    angle_todo = (angle_targ - s[4]) * 0.5 - s[5] * 1.0
    hover_todo = (hover_targ - s[1]) * 0.5 - s[3] * 0.5
    if s[6] or s[7]:
        # After touchdown only the fall is damped.
        angle_todo = 0.0
        hover_todo = -s[3] * 0.5
    return float(angle_todo), float(hover_todo)


def good_actions(state: np.ndarray) -> frozenset[int]:
    """The actions that make a correction one of the heuristic's controllers asks for.

    The main engine when the height controller asks for thrust, the right engine (turns
    clockwise) when the angle must decrease, the left engine when it must increase; doing
    nothing when neither asks for anything. The heuristic's own action is always among them.
    """
    angle_todo, hover_todo = controller_errors(state)
    good = set()
    if hover_todo > DEAD_BAND:
        good.add(MAIN_ENGINE)
    if angle_todo < -DEAD_BAND:
        good.add(RIGHT_ENGINE)
    if angle_todo > DEAD_BAND:
        good.add(LEFT_ENGINE)
    return frozenset(good or {NONE})


class LunarLanderOracle:
    """Advises gymnasium's heuristic action; feedback +1 for any correction it would also make.

    Feedback is +1 for the heuristic's action and for an action that serves the heuristic's
    other controller when both ask for a correction (e.g. the main engine while the lander also
    leans too far): the heuristic only breaks that tie by urgency, and a lander flown by
    picking among these actions at random still lands safely most of the time. All other
    actions, and doing nothing while a correction is due, get -1.
    """

    default_probability: ClassVar[float] = 0.1
    """Chance per step that the oracle interacts: steps come every 63 ms as on Mountain Car, but
    with four actions and a harder task twice Mountain Car's 5 %, about 30 interactions in a
    typical 300-step landing."""

    def advice(self, env: Any, state: Any) -> int:
        """Gymnasium's heuristic action for the observation ``state``."""
        return int(heuristic(_DISCRETE_ENV, np.asarray(state)))

    def feedback(self, env: Any, state: Any, action: int) -> int:
        """+1 if ``action`` is a correction the heuristic asks for in ``state``, else -1."""
        return 1 if int(action) in good_actions(np.asarray(state)) else -1
