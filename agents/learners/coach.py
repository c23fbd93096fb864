"""F as a policy: COACH, Convergent Actor-Critic by Humans (MacGlashan et al. 2017).

COACH reads feedback as a judgement of the executed action relative to what the agent usually
does: the advantage A(s, a) of the action under the current policy. The policy-gradient
theorem then says to move a softmax actor along ``feedback * grad log pi(a | s)``; the feedback
takes the place of the advantage, and a policy that already does the good thing stops moving.

The actor is linear in the state features, one row per action (thesis appendix A):
``pi(a | s) = softmax(theta phi(s))_a``. Feedback arrives late; the framework's credit window
(``agents.credit``, with the latency-corrected display times of the live page) gives the
(features, action, weight) of the actions it judged, the human delay window of COACH. The
eligibility trace keeps the credited gradients for later feedback, decayed by ``lam`` at every
step:

    e <- lam^(steps since the last feedback) e + sum_i w_i grad log pi(a_i | s_i)
    theta <- theta + alpha * feedback * e

``lam = 0`` uses the window alone. The agent acts by sampling from pi (``values`` returns the
logits plus Gumbel noise, whose argmax is a sample of the softmax), in training and evaluation
alike, since the policy it learns is stochastic; ``sample = False`` acts on the most likely
action instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.base import restored_array
from agents.models import LinearModel


def softmax(logits: np.ndarray) -> np.ndarray:
    """The softmax of ``logits`` along the last axis, computed stably."""
    z = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


def log_policy_gradient(theta: np.ndarray, phi: np.ndarray, action: int) -> np.ndarray:
    """grad_theta log pi(action | s) of the linear softmax: row b is (1[b = a] - pi_b) phi."""
    pi = softmax(theta @ phi)
    indicator = np.zeros_like(pi)
    indicator[action] = 1.0
    return np.multiply.outer(indicator - pi, phi)


class Coach:
    """COACH's softmax actor over state features, updated by credited feedback.

    Args:
        n_features: length of the state features.
        n_actions: number of actions.
        alpha: step size of the actor.
        lam: decay of the eligibility trace per step (0: the credit window alone).
        sample: act by sampling the softmax (True) or by its most likely action.
        seed: seeds the sampling.
    """

    def __init__(
        self,
        n_features: int,
        n_actions: int,
        alpha: float = 0.05,
        lam: float = 0.0,
        sample: bool = True,
        seed: int = 0,
    ) -> None:
        if not 0.0 <= lam < 1.0:
            raise ValueError(f"lam must lie in [0, 1), got {lam}")
        self.n_actions = int(n_actions)
        self.alpha = float(alpha)
        self.lam = float(lam)
        self.sample = bool(sample)
        self.model = LinearModel(n_features, n_actions)
        self.e = np.zeros_like(self.model.theta)
        """The eligibility trace of credited gradients, shaped like the weights."""
        self.rng = np.random.default_rng(seed)

    def probabilities(self, phi: np.ndarray) -> np.ndarray:
        """pi(. | s): the policy's probability of every action in the state ``phi``."""
        return softmax(self.model.values(phi))

    def values(self, phi: np.ndarray) -> np.ndarray:
        """The logits, plus Gumbel noise when sampling: their argmax is the action taken."""
        logits = self.model.values(phi)
        if not self.sample:
            return logits
        return logits + self.rng.gumbel(size=self.n_actions)

    def begin_episode(self) -> None:
        """A new episode: the trace of the last one is no longer eligible."""
        self.e.fill(0.0)

    def update(self, value: float, credited: list[tuple[np.ndarray, int, float]]) -> None:
        """Feedback ``value`` as the advantage of the credited actions: one actor step."""
        if not credited:
            return
        theta = self.model.theta
        for phi, action, weight in credited:
            self.e += weight * log_policy_gradient(theta, phi, action)
        theta += (self.alpha * value) * self.e

    def idle(self) -> None:
        """A step without feedback: the trace decays."""
        self.e *= self.lam

    def state_dict(self) -> dict[str, Any]:
        """The actor's weights, the trace and the sampling generator."""
        return {"model": self.model.state_dict(), "e": self.e, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the state of a saved actor of the same shape."""
        self.model.load_state_dict(state["model"])
        self.e = restored_array("e", state["e"], self.model.theta.shape, np.float64)
        self.rng.bit_generator.state = state["rng"]
