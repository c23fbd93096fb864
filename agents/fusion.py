"""Fusion: one action from several weighted models (thesis 3.1).

Action Biasing adds the weighted models; Control Sharing picks one model at random with
probabilities from the weights and follows its argmax, with Q as the default.
"""

from __future__ import annotations

import numpy as np

HUMAN_MODELS = ("f", "a", "a_s")


def argmax_random(
    values: np.ndarray, rng: np.random.Generator, allowed: np.ndarray | None = None
) -> int:
    """The index of the largest allowed value (None: all allowed), ties broken at random."""
    if allowed is not None and not allowed.all():
        values = np.where(allowed, values, -np.inf)
    best = np.flatnonzero(values == values.max())
    return int(best[0]) if best.size == 1 else int(rng.choice(best))


def action_biasing(
    values: dict[str, np.ndarray],
    weights: dict[str, float],
    rng: np.random.Generator,
    allowed: np.ndarray | None = None,
) -> int:
    """argmax_a sum_m w_m M(s, a) (thesis 3.1, Action Biasing)."""
    used = [(w, values[name]) for name, w in weights.items() if w != 0.0 and name in values]
    if len(used) == 1 and used[0][0] > 0.0:
        # One model with a positive weight: its argmax, without the arithmetic.
        return argmax_random(used[0][1], rng, allowed)
    total = sum((w * v for w, v in used), np.zeros(len(next(iter(values.values())))))
    return argmax_random(total, rng, allowed)


def control_sharing_probabilities(weights: dict[str, float]) -> dict[str, float]:
    """Pr(follow argmax of each model): min(w_m, w_m / sum of human w), the rest to Q (3.1)."""
    human = {m: weights.get(m, 0.0) for m in HUMAN_MODELS if weights.get(m, 0.0) > 0.0}
    total = sum(human.values())
    probs = {m: min(w, w / total) for m, w in human.items()}
    probs["q"] = max(0.0, 1.0 - sum(probs.values()))
    return probs


def control_sharing(
    values: dict[str, np.ndarray],
    weights: dict[str, float],
    rng: np.random.Generator,
    allowed: np.ndarray | None = None,
) -> int:
    """Follow one model's argmax, chosen with the Control Sharing probabilities."""
    probs = control_sharing_probabilities(weights)
    models = [m for m in probs if probs[m] > 0.0 and m in values]
    if not models:
        # No Q model and no weight yet (e.g. Advised TAMER before the first interaction).
        models, p = [m for m in values], None
    else:
        p = np.array([probs[m] for m in models])
        p = p / p.sum()
    chosen = models[int(rng.choice(len(models), p=p))] if len(models) > 1 else models[0]
    return argmax_random(values[chosen], rng, allowed)


FUSIONS = {"ab": action_biasing, "cs": control_sharing}

FUSION_C = {"ab": 50.0, "cs": 2.0}
"""The weight C of each human model's trace that goes with each fusion when a configuration
sets none: 50 with Action Biasing (5.2.3, 5.3.3), 2 with Control Sharing (5.3.3). Under Control
Sharing the human model is followed with probability min(w, ...), so with C = 50 any non-zero
trace gives probability 1 and Control Sharing would act as Action Biasing does."""
