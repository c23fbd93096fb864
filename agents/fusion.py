"""Fusion: one action from several weighted models (thesis 3.1).

Action Biasing adds the weighted models; Control Sharing picks one model at random with
probabilities from the weights and follows its argmax, with Q as the default.
"""

from __future__ import annotations

import numpy as np

HUMAN_MODELS = ("f", "a", "a_s")


def argmax_random(values: np.ndarray, rng: np.random.Generator, allowed: np.ndarray) -> int:
    """The index of the largest allowed value, ties broken at random."""
    masked = np.where(allowed, values, -np.inf)
    best = np.flatnonzero(masked == masked.max())
    return int(best[0] if len(best) == 1 else rng.choice(best))


def action_biasing(
    values: dict[str, np.ndarray],
    weights: dict[str, float],
    rng: np.random.Generator,
    allowed: np.ndarray,
) -> int:
    """argmax_a sum_m w_m M(s, a) (thesis 3.1, Action Biasing)."""
    n = len(allowed)
    total = np.zeros(n)
    for name, w in weights.items():
        if w != 0.0 and name in values:
            total += w * values[name]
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
    allowed: np.ndarray,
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
