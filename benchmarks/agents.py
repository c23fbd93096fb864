"""Steps per second of the learners on Mountain Car, beside minimal hand-written loops.

Run ``python benchmarks/agents.py [--steps N]``. Each row drives gymnasium's MountainCar-v0
dynamics (``gymnasium.make("MountainCar-v0").unwrapped``) with a greedy policy, learning at every
step, and episodes truncated at 200 steps. The minimal loop is what one would write by hand in
numpy; the framework must reach at least half its rate.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.features import TileCoding  # noqa: E402
from agents.learners.sarsa import SarsaLambda  # noqa: E402

MAX_STEPS = 200
N_TILINGS = 8
TILES = 8
ALPHA = 0.1 / N_TILINGS
GAMMA = 1.0
LAM = 0.9


def _mountain_car() -> gym.Env:
    return gym.make("MountainCar-v0").unwrapped


def minimal_sarsa(steps: int, seed: int = 0) -> float:
    """Seconds for ``steps`` steps of a hand-written numpy SARSA(lambda) tile-coding loop."""
    env = _mountain_car()
    low, high = env.observation_space.low.astype(np.float64), env.observation_space.high
    per_width = TILES / (high - low)
    offsets = (np.arange(N_TILINGS)[:, None] * np.array([1, 3]) % N_TILINGS) / N_TILINGS
    side = TILES + 1
    strides = np.array([side, 1])
    base = np.arange(N_TILINGS) * side * side
    w = np.zeros((3, N_TILINGS * side * side))
    e = np.zeros_like(w)

    def active(s: np.ndarray) -> np.ndarray:
        x = np.minimum(np.maximum((s - low) * per_width, 0.0), TILES)
        return (x + offsets).astype(np.int64).dot(strides) + base

    s, _ = env.reset(seed=seed)
    idx = active(s)
    a = int(np.argmax(w[:, idx].sum(axis=1)))
    t = 0
    start = time.perf_counter()
    for _ in range(steps):
        s2, r, terminal, _, _ = env.step(a)
        t += 1
        idx2 = active(s2)
        q2 = w[:, idx2].sum(axis=1)
        a2 = int(np.argmax(q2))
        delta = r + (0.0 if terminal else GAMMA * q2[a2]) - w[a, idx].sum()
        e *= GAMMA * LAM
        e[a, idx] = 1.0
        w += (ALPHA * delta) * e
        if terminal or t == MAX_STEPS:
            s, _ = env.reset()
            e.fill(0.0)
            t = 0
            idx = active(s)
            a = int(np.argmax(w[:, idx].sum(axis=1)))
        else:
            idx, a = idx2, a2
    return time.perf_counter() - start


def framework_sarsa(steps: int, seed: int = 0) -> float:
    """Seconds for ``steps`` steps of ``TileCoding`` + ``SarsaLambda`` with dense features."""
    env = _mountain_car()
    features = TileCoding(env.observation_space.low, env.observation_space.high, N_TILINGS, TILES)
    learner = SarsaLambda(features.n_features, 3, alpha=ALPHA, gamma=GAMMA, lam=LAM)
    s, _ = env.reset(seed=seed)
    phi = features(s)
    a = int(np.argmax(learner.values(phi)))
    t = 0
    start = time.perf_counter()
    for _ in range(steps):
        s2, r, terminal, _, _ = env.step(a)
        t += 1
        phi2 = features(s2)
        a2 = int(np.argmax(learner.values(phi2)))
        learner.update(phi, a, float(r), phi2, a2, terminal)
        if terminal or t == MAX_STEPS:
            s, _ = env.reset()
            learner.begin_episode()
            t = 0
            phi = features(s)
            a = int(np.argmax(learner.values(phi)))
        else:
            phi, a = phi2, a2
    return time.perf_counter() - start


def _rate(run, steps: int, repeats: int) -> float:
    return steps / min(run(steps) for _ in range(repeats))


def sarsa_rows(steps: int = 20_000, repeats: int = 3) -> list[dict[str, object]]:
    """Rows of steps per second (best of ``repeats``) for the minimal loop and the framework."""
    minimal = _rate(minimal_sarsa, steps, repeats)
    framework = _rate(framework_sarsa, steps, repeats)
    return [
        {"name": "SARSA(lambda), minimal numpy loop", "steps_per_s": minimal, "relative": 1.0},
        {
            "name": "SARSA(lambda), TileCoding + SarsaLambda",
            "steps_per_s": framework,
            "relative": framework / minimal,
        },
    ]


def print_table(rows: list[dict[str, object]]) -> None:
    """Prints rows of ``name``, ``steps_per_s`` and ``relative`` side by side."""
    width = max(len(str(row["name"])) for row in rows)
    print(f"{'learner':<{width}}  {'steps/s':>9}  {'vs minimal':>10}")
    for row in rows:
        print(f"{row['name']:<{width}}  {row['steps_per_s']:>9,.0f}  {row['relative']:>10.2f}")


def main(argv: list[str] | None = None) -> None:
    """Measures every row and prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="steps per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="measurements, best one kept")
    args = parser.parse_args(argv)
    print(f"Mountain Car, {args.steps} steps, best of {args.repeats}")
    print_table(sarsa_rows(args.steps, args.repeats))


if __name__ == "__main__":
    main()
