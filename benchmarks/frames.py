"""Frame cost per environment: our PNG pipelines against gymnasium's render and Pillow's PNG.

For each env, frames are taken along real episodes (fixed seed; the oracle's policy on Mountain
Car, gymnasium's heuristic on Lunar Lander, random actions elsewhere). On the thesis's four envs
ours is ``render_indexed`` followed by ``encode_indexed_png``; the baseline is gymnasium's own
``render()`` (for the grids, which gymnasium does not have, our RGB ``render()``) followed by
Pillow's PNG encoder at its default settings. On any other gymnasium env (MiniGrid, ALE Pong,
CartPole, Mountain Car Continuous) the env is made as a live run makes it (``envs.make_env``:
the ``StudyEnv`` adapter); ours is the adapter's ``render()`` (for MiniGrid the incremental
``envs.minigrid_frames``, elsewhere the env's own) encoded by ``FrameEncoder.encode_rgb``
(palette or RGB PNG, the generic path), the baseline gymnasium's ``render()`` of the same
state encoded by Pillow. Before the measured frames the same episodes are played once
unmeasured, so that MiniGrid's tile cache holds their tiles, as in a server that has shown a
few episodes (a first-time tile costs milliseconds, once per process). *whole* compresses
every frame's rows anew; *banded* is the live runs' encoder, which compresses again only the
bands of rows that changed. *limit* is the speed-up an encoder that took no time at all would
reach (the baseline's total over our render alone): where the render is most of the cost, no
encoder reaches 3×. Times are the CPU time of the measuring thread
(``time.thread_time``), so that a machine shared with other work measures what each frame costs,
not how long the process waited for a core. Run: ``python benchmarks/frames.py --frames 500``.
"""

from __future__ import annotations

import argparse
import importlib
import io
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs.frames import FrameEncoder, encode_indexed_png  # noqa: E402


@dataclass(frozen=True)
class Case:
    """One environment to measure."""

    name: str
    entry: str
    """``module:Class`` of our env, or a gymnasium id (``"module:EnvId"`` imports the module
    that registers it) for the generic path."""
    baseline_id: str | None
    """Gymnasium id whose ``render()`` is the baseline; None: the env's own ``render()``."""
    policy: str
    """``random``, ``oracle`` (Mountain Car) or ``heuristic`` (Lunar Lander)."""
    generic: bool = False
    """True: any gymnasium env, encoded from ``render()`` by ``FrameEncoder.encode_rgb``."""


CASES = (
    Case("gridworld", "envs.gridworld:Gridworld", None, "random"),
    Case("taxi", "envs.taxi:Taxi", None, "random"),
    Case("mountain_car", "envs.mountain_car:MountainCar", "MountainCar-v0", "oracle"),
    Case("lunar_lander", "envs.lunar_lander:LunarLander", "LunarLander-v3", "heuristic"),
    Case("minigrid", "minigrid:MiniGrid-DoorKey-5x5-v0", None, "random", generic=True),
    Case("pong", "ale_py:ALE/Pong-v5", None, "random", generic=True),
    Case("cartpole", "CartPole-v1", None, "random", generic=True),
    Case("mcar_cont", "MountainCarContinuous-v0", None, "random", generic=True),
)


@dataclass
class Timings:
    """Summed seconds and bytes over the measured frames."""

    render: float = 0.0
    encode: float = 0.0
    size: int = 0
    base_render: float = 0.0
    base_encode: float = 0.0
    base_size: int = 0
    banded: float = 0.0
    """Encoding with the live runs' ``FrameEncoder`` (only changed bands compressed again)."""
    banded_size: int = 0
    frames: int = 0
    kind: str = "palette"
    """What the generic path sent last: ``palette`` or ``RGB``."""


def load_env(case: Case) -> Any:
    """The case's env with rgb_array rendering, or None if it does not exist."""
    if case.generic:
        from envs import make_env
        from envs.spec import EnvError

        try:
            return make_env(case.entry)  # the StudyEnv adapter, as a live run makes it
        except EnvError:
            return None
    module_name, cls_name = case.entry.split(":")
    try:
        cls = getattr(importlib.import_module(module_name), cls_name)
    except (ImportError, AttributeError):
        return None
    try:
        return cls(render_mode="rgb_array")
    except TypeError:
        return cls()


def make_policy(case: Case, env: Any, seed: int) -> Callable[[Any], Any]:
    """The action chooser for the measured episodes."""
    if case.policy == "oracle":
        from envs.teachers.mountain_car_oracle import MountainCarOracle

        oracle = MountainCarOracle()
        return lambda obs: oracle.advice(env, obs)
    if case.policy == "heuristic":
        from gymnasium.envs.box2d.lunar_lander import heuristic

        return lambda obs: int(heuristic(env, obs))
    env.action_space.seed(seed)
    if hasattr(env.action_space, "n"):
        return lambda obs: int(env.action_space.sample())
    return lambda obs: env.action_space.sample()  # a Box: a random continuous action


def pillow_png(rgb: np.ndarray) -> bytes:
    """Pillow's PNG of an RGB frame at default settings."""
    buffer = io.BytesIO()
    Image.fromarray(rgb).save(buffer, "PNG")
    return buffer.getvalue()


def play(env: Any, policy: Callable[[Any], Any], seed: int, frames: int) -> Any:
    """Yield ``frames`` times along episodes from ``seed`` on (the next seed after each end),
    stepping ``env`` by ``policy`` after each."""
    episode_seed = seed
    obs, _ = env.reset(seed=episode_seed)
    for _ in range(frames):
        yield
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            episode_seed += 1
            obs, _ = env.reset(seed=episode_seed)


def measure_generic(case: Case, env: Any, frames: int, seed: int) -> Timings:
    """Time the generic path (the adapter's ``render()``, our encoder) and the baseline
    (gymnasium's ``render()``, Pillow) on the same ``frames`` states of ``env``."""
    gymnasium_render = env.inner.render
    # Warm-up: the same episodes once, unmeasured (MiniGrid's tile cache, pygame's surface).
    for _ in play(env, make_policy(case, env, seed), seed, frames):
        env.render()
        gymnasium_render()
    whole, banded = FrameEncoder(reuse=False), FrameEncoder()
    t = Timings()
    clock = time.thread_time  # CPU time: what other processes on the machine take is not ours
    for k, _ in enumerate(play(env, make_policy(case, env, seed), seed, frames)):
        if k == 0:  # the palette is learned from the first frame
            whole.encode_rgb(env.render())
        # Which side goes first alternates, so that neither always meets the caches the other
        # filled.
        for side in (0, 1) if k % 2 else (1, 0):
            start = clock()
            if side == 0:
                rgb = env.render()
                rendered = clock()
                png = whole.encode_rgb(rgb)
                encoded = clock()
                t.render += rendered - start
                t.encode += encoded - rendered
                t.size += len(png)
                start = clock()
                t.banded_size += len(banded.encode_rgb(rgb))
                t.banded += clock() - start
            else:
                rgb = gymnasium_render()
                rendered = clock()
                base_png = pillow_png(rgb)
                t.base_render += rendered - start
                t.base_encode += clock() - rendered
                t.base_size += len(base_png)
        t.frames += 1
    t.kind = "palette" if banded.palette is not None else "RGB"
    return t


def measure(case: Case, env: Any, frames: int, seed: int) -> Timings:
    """Time our pipeline and the baseline on the same ``frames`` states."""
    import gymnasium as gym

    base = gym.make(case.baseline_id, render_mode="rgb_array") if case.baseline_id else None
    policy = make_policy(case, env, seed)
    episode_seed = seed
    obs, _ = env.reset(seed=episode_seed)
    if base is not None:
        base.reset(seed=episode_seed)
    # Warm-up: caches (our background, pygame's display) are built once, not per frame.
    env.render_indexed()
    if base is not None:
        base.render()

    t = Timings()
    banded = FrameEncoder()
    clock = time.thread_time  # CPU time: what other processes on the machine take is not ours
    for _ in range(frames):
        start = clock()
        index, palette = env.render_indexed()
        rendered = clock()
        png = encode_indexed_png(index, palette)
        encoded = clock()
        t.render += rendered - start
        t.encode += encoded - rendered
        t.size += len(png)
        start = clock()
        t.banded_size += len(banded.encode(index, palette))
        t.banded += clock() - start

        start = clock()
        rgb = base.render() if base is not None else env.render()
        rendered = clock()
        base_png = pillow_png(rgb)
        encoded = clock()
        t.base_render += rendered - start
        t.base_encode += encoded - rendered
        t.base_size += len(base_png)
        t.frames += 1

        action = policy(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if base is not None:
            base.step(action)
        if terminated or truncated:
            episode_seed += 1
            obs, _ = env.reset(seed=episode_seed)
            if base is not None:
                base.reset(seed=episode_seed)
    if base is not None:
        base.close()
    return t


def print_table(rows: list[tuple[str, Timings]]) -> None:
    """Milliseconds per frame and bytes per frame, ours next to the baseline."""
    header = (
        f"{'env':<13} {'PNG':<7} {'render':>7} {'encode':>7} {'total':>7} {'bytes':>7} │"
        f" {'base render':>11} {'base PNG':>9} {'base total':>10} {'bytes':>7} │"
        f" {'speed-up':>8} │ {'banded':>7} {'bytes':>7} {'speed-up':>8} │ {'limit':>6}"
    )
    print(
        "ms per frame; ours = render_indexed (thesis envs) or render() + our PNG,"
        " base = render() + Pillow PNG"
    )
    print(header)
    print("─" * len(header))
    for name, t in rows:
        n = t.frames
        render = t.render / n * 1e3
        ours = render + t.encode / n * 1e3
        banded = render + t.banded / n * 1e3
        base = (t.base_render + t.base_encode) / n * 1e3
        print(
            f"{name:<13} {t.kind:<7} {render:7.3f} {t.encode / n * 1e3:7.3f} {ours:7.3f}"
            f" {t.size // n:7d} │ {t.base_render / n * 1e3:11.3f} {t.base_encode / n * 1e3:9.3f}"
            f" {base:10.3f} {t.base_size // n:7d} │ {base / ours:7.1f}x"
            f" │ {t.banded / n * 1e3:7.3f} {t.banded_size // n:7d} {base / banded:7.1f}x"
            f" │ {base / render:5.1f}x"
        )


def main(argv: list[str] | None = None) -> None:
    """Measure every env that exists and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=300, help="frames measured per env")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument(
        "--envs", nargs="*", default=[c.name for c in CASES], help="which envs to measure"
    )
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be at least 1")

    rows = []
    for case in CASES:
        if case.name not in args.envs:
            continue
        env = load_env(case)
        if env is None:
            print(f"skipping {case.name}: {case.entry} is not available")
            continue
        run = measure_generic if case.generic else measure
        rows.append((case.name, run(case, env, args.frames, args.seed)))
        env.close()
    if rows:
        print_table(rows)


if __name__ == "__main__":
    main()
