"""A hand-written CartPole-v1 controller, the policy oracle of ``experiments/cartpole.toml``.

Push the cart towards the side the pole falls to, judged by the pole's angle and angular
velocity, with small terms that keep the cart near the centre and slow. From every start state
of CartPole-v1 it balances the pole for the full 500 steps (``tests/envs/test_policy_oracle.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

LEFT, RIGHT = 0, 1
GAINS = np.array([0.1, 0.3, 3.0, 1.0])
"""Weights of cart position, cart velocity, pole angle and pole angular velocity."""


def balance(observation: Any) -> int:
    """Right (1) when the weighted state leans right, else left (0)."""
    return RIGHT if float(np.dot(GAINS, np.asarray(observation, dtype=np.float64))) > 0 else LEFT
