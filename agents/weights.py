"""Weight rules: how much each model counts at a step (thesis 3.1.1-3.1.8).

A rule sees, per step, the features of the state in each channel and whether feedback or advice
came; it answers with a weight per model: ``q`` (reward), ``f`` (feedback), ``a`` (advice) and, for
Supervised Advice, ``a_s`` (the advice given at this very step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

Weights = dict[str, float]


def trace_weight(xi: np.ndarray, phi: np.ndarray, c: float) -> float:
    """C * xi^T f / ||f||_1 (thesis 3.1.4)."""
    norm = float(np.abs(phi).sum())
    return 0.0 if norm == 0.0 else c * float(xi @ phi) / norm


def bump_trace(xi: np.ndarray, phi: np.ndarray, a: float) -> np.ndarray:
    """xi <- min(xi + A f, 1), the trace update on interaction (thesis 3.1.4)."""
    return np.minimum(xi + a * phi, 1.0)


@dataclass
class FixedWeights:
    """Constant weights: TAMER (w_F = 1), Advice (w_A = 1), SARSA and DQN (w_Q = 1)."""

    q: float = 0.0
    f: float = 0.0
    a: float = 0.0

    def begin_episode(self) -> None:
        """Fixed weights carry nothing between steps."""

    def weights(self, phis: dict[str, np.ndarray], advised_now: bool) -> Weights:
        """The configured weights, whatever happened."""
        return {"q": self.q, "f": self.f, "a": self.a}

    def step(self, phis: dict[str, np.ndarray], feedback: bool, advice: bool) -> None:
        """Nothing to update."""

    def state_dict(self) -> dict[str, Any]:
        """Nothing is learned: the configuration is all."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Nothing to restore."""


@dataclass
class AdviceGate:
    """Advice given for this state is followed, otherwise the default model.

    SRL (3.1.3): w_A = 1 if advice provided else 0, w_Q = 1 - w_A.
    Supervised Advice (3.1.8): the same gate between A_S (``a_s``) and the learned A_A (``a``).
    """

    default: str = "q"
    advised: str = "a"

    def begin_episode(self) -> None:
        """The gate carries nothing between steps."""

    def weights(self, phis: dict[str, np.ndarray], advised_now: bool) -> Weights:
        """All weight on the advised model when advice came for this state, else on the default."""
        w = 1.0 if advised_now else 0.0
        return {self.advised: w, self.default: 1.0 - w}

    def step(self, phis: dict[str, np.ndarray], feedback: bool, advice: bool) -> None:
        """Nothing to update."""

    def state_dict(self) -> dict[str, Any]:
        """Nothing is learned: the configuration is all."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Nothing to restore."""


@dataclass
class SimultaneousTraces:
    """Traces xi per human channel that rise on interaction and decay otherwise.

    Sim TAMER (3.1.4) traces ``f``, Sim Advice (3.1.5) traces ``a``, Simultaneous (3.1.6) both;
    w_Q = 1 and w_c = C_c xi_c^T f / ||f||_1. Advised TAMER (3.1.7) is ``decay=False``,
    ``use_q=False``: traces never decay and w_F, w_A are normalised to sum to one.
    """

    channels: tuple[str, ...] = ("f",)
    lambda_sim: float = 0.9
    """Decay of the traces in a step without interaction."""
    a: float = 0.7
    """Increment A of a trace on interaction."""
    c: dict[str, float] = field(default_factory=lambda: {"f": 50.0, "a": 50.0})
    """Scale C per channel (C_F, C_A)."""
    decay: bool = True
    use_q: bool = True
    xi: dict[str, np.ndarray] = field(default_factory=dict)

    def begin_episode(self) -> None:
        """Traces live across episodes: what was taught stays trusted until it decays."""

    def _trace(self, channel: str, phi: np.ndarray) -> np.ndarray:
        if channel not in self.xi:
            self.xi[channel] = np.zeros_like(phi, dtype=float)
        return self.xi[channel]

    def weights(self, phis: dict[str, np.ndarray], advised_now: bool) -> Weights:
        """w_Q = 1 (or 0), w_c from the traces; normalised when there is no Q (3.1.7)."""
        raw = {
            ch: trace_weight(self._trace(ch, phis[ch]), phis[ch], self.c.get(ch, 1.0))
            for ch in self.channels
        }
        if not self.use_q:
            total = sum(raw.values())
            n = len(raw)
            # Before any interaction both traces are zero: share equally rather than divide by 0.
            raw = {ch: (w / total if total > 0 else 1.0 / n) for ch, w in raw.items()}
            return {"q": 0.0, **raw}
        return {"q": 1.0, **raw}

    def step(self, phis: dict[str, np.ndarray], feedback: bool, advice: bool) -> None:
        """Raise the trace of a channel that was used in this step, decay the others."""
        given = {"f": feedback, "a": advice}
        for ch in self.channels:
            xi = self._trace(ch, phis[ch])
            if given[ch]:
                self.xi[ch] = bump_trace(xi, phis[ch], self.a)
            elif self.decay:
                self.xi[ch] = self.lambda_sim * xi

    def state_dict(self) -> dict[str, Any]:
        """The traces xi of the channels that have one yet."""
        return {"xi": dict(self.xi)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take saved traces of this rule's channels."""
        xi = state["xi"]
        unknown = set(xi) - set(self.channels)
        if unknown:
            raise ValueError(f"traces of {sorted(unknown)}, but this rule traces {self.channels}")
        for ch, trace in xi.items():
            if not isinstance(trace, np.ndarray) or trace.ndim != 1:
                raise ValueError(f"the trace of {ch!r} must be a 1-D array")
        self.xi = {ch: trace.copy() for ch, trace in xi.items()}


def weight_rule_from_config(cfg: dict) -> FixedWeights | AdviceGate | SimultaneousTraces:
    """Build a weight rule from ``{"kind": "fixed"|"gate"|"traces", ...}``."""
    cfg = dict(cfg)
    kind = cfg.pop("kind", None)
    kinds = {"fixed": FixedWeights, "gate": AdviceGate, "traces": SimultaneousTraces}
    if kind not in kinds:
        raise ValueError(f"weights: unknown kind {kind!r}; expected one of {sorted(kinds)}")
    cls = kinds[kind]
    allowed = set(cls.__dataclass_fields__) - {"xi"}
    unknown = set(cfg) - allowed
    if unknown:
        raise ValueError(
            f"weights ({kind}): unknown key(s) {sorted(unknown)}; "
            f"expected some of {sorted(allowed)}"
        )
    if "channels" in cfg:
        cfg["channels"] = tuple(cfg["channels"])
    return cls(**cfg)
