"""What a simulated participant presses on the frames its page paints (sim_client.py)."""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Any, Protocol


@dataclass
class Paint:
    """A frame as the page painted it."""

    seq: int
    header: dict[str, Any]
    t: float
    """Browser seconds of the paint."""

    @property
    def step(self) -> int:
        """The step the frame shows."""
        return int(self.header["step"])


class Behaviour(Protocol):
    """What a participant presses on seeing a frame: (seconds after the paint, message fields)."""

    def react(self, page: Any, paint: Paint) -> list[tuple[float, dict[str, Any]]]:
        """The presses this frame provokes."""
        ...


class OracleBehaviour:
    """The thesis's oracle as a participant: on a painted frame, with probability p, press the
    oracle's feedback on the planned action or its advice, ``reaction`` seconds later. ``env``
    is the condition's env (a name or an ``EnvSpec``); ``oracle``, if given, teaches it
    instead of the env's own."""

    def __init__(
        self,
        env: Any,
        kinds: tuple[str, ...],
        probability: float,
        reaction: tuple[float, float] = (0.0, 0.0),
        seed: int = 0,
        oracle: Any = None,
    ) -> None:
        from envs import make_env
        from envs.teachers import make_oracle

        self.env = make_env(env)  # a name, an id or an EnvSpec
        self.oracle = make_oracle(env) if oracle is None else oracle
        self.kinds = kinds
        self.probability = probability
        self.reaction = reaction
        self.rng = random.Random(seed)

    def react(self, page: Any, paint: Paint) -> list[tuple[float, dict[str, Any]]]:
        """At most one press per frame, of a kind drawn from ``kinds``."""
        header = paint.header
        if header.get("planned") is None or self.rng.random() >= self.probability:
            return []
        state = header["observation"]
        kind = self.rng.choice(self.kinds)
        if kind == "feedback":
            fields = {
                "type": "feedback",
                "value": int(self.oracle.feedback(self.env, state, header["planned"])),
            }
        else:
            fields = {"type": "advice", "action": int(self.oracle.advice(self.env, state))}
        return [(self.rng.uniform(*self.reaction), fields)]
