"""Preference queries answered by a simulated page (``server.live.sim_client``)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from server.live.sim_client import SimulatedPage


class PreferenceOracle:
    """B-Pref's oracle as a participant answering preference queries from the frames it was
    shown: the clip with the higher true return (each step's -1 plus the env's shaping
    potential, ``envs.teachers.preference_teachers``) is better; equal returns are equal."""

    def __init__(self, env: str) -> None:
        from envs import make_env
        from envs.teachers.preference_teachers import POTENTIALS

        self.env = make_env(env)
        self.potential = POTENTIALS[env]

    def clip_return(self, page: SimulatedPage, clip: dict[str, Any]) -> float:
        """The clip's true return, from the observations of the frames the page painted."""
        states = [page.headers[seq]["observation"] for seq in clip["frames"]]
        steps = clip["last"] - clip["first"] + 1
        return -steps + self.potential(self.env, states[-1]) - self.potential(self.env, states[0])

    def answer(self, page: SimulatedPage, query: dict[str, Any]) -> str:
        """left, right or equal."""
        left, right = self.clip_return(page, query["left"]), self.clip_return(page, query["right"])
        return "left" if left > right else "right" if right > left else "equal"
