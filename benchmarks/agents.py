"""Steps per second of Coachable's agents, each beside a minimal hand-written loop.

Run ``python benchmarks/agents.py [--steps N] [--repeats N] [--only sarsa,algorithms,deep,credit]``.
One table per section; every rate is the best of ``--repeats`` measurements, taken in turns so
that a busy machine slows every row of a table alike.

- ``sarsa``: SARSA(lambda) with tile coding on Mountain Car: a minimal numpy loop on gymnasium's
  MountainCar-v0, ``TileCoding`` + ``SarsaLambda`` in the same loop, and the full agent
  (``make_agent("sarsa", "mountain_car")``) in the real episode loop. The framework must reach
  at least half the minimal loop's rate.
- ``algorithms``: every linear algorithm of the registry on Mountain Car at the thesis's
  defaults, driven by ``agents.episode.run_episode`` with the Mountain Car oracle teacher (as the
  simulator does); env steps per second, the env's step included.
- ``deep``: DQN, DeepTAMER and DeepAdvice on Lunar Lander the same way, and Double DQN gradient
  updates per second beside the equivalent plain torch loop (from ``benchmarks/dqn.py``).
- ``credit``: TAMER with the uniform reaction-window credit and feedback at every step, at
  episode lengths 200 and 5000: the cost of credit assignment must not grow with the episode.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

# The repo root first: run as a script, this folder would come first and this file would shadow
# the agents package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from agents.agent import FusionAgent  # noqa: E402
from agents.episode import Episode, run_episode  # noqa: E402
from agents.features import TileCoding  # noqa: E402
from agents.learners.sarsa import SarsaLambda  # noqa: E402
from agents.registry import ALGORITHMS, make_agent  # noqa: E402
from benchmarks import dqn as dqn_bench  # noqa: E402
from envs import make_env  # noqa: E402
from envs.teachers import make_oracle  # noqa: E402
from envs.teachers.base import Teacher  # noqa: E402
from envs.teachers.mountain_car_oracle import NONE  # noqa: E402
from envs.teachers.oracle_teacher import OracleTeacher, make_teacher  # noqa: E402

SECTIONS = ("sarsa", "algorithms", "deep", "credit")
DEEP = ("dqn", "deep_tamer", "deep_advice")
LINEAR = tuple(name for name in ALGORITHMS if name not in DEEP)
CREDIT_LENGTHS = (200, 5000)
CREDIT_DELAY = 0.3
"""Seconds from a step appearing on screen to the feedback on it: inside the 0.2-0.9 s window."""
REFERENCE_PLAIN_DQN = "plain torch loop, fused Adam"
"""The plain loop equivalent to ``DoubleDQN``, which also steps a fused Adam on the CPU."""

MAX_STEPS = 200
N_TILINGS = 8
TILES = 8
ALPHA = 0.1 / N_TILINGS
GAMMA = 1.0
LAM = 0.9

Row = dict[str, Any]
K = TypeVar("K")


# -- SARSA(lambda): the minimal loop and the framework's parts ----------------------------------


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


# -- the full framework: agents in the real episode loop ----------------------------------------


@dataclass
class Run:
    """One timed measurement: how many steps (or updates) took how many seconds."""

    count: int
    seconds: float
    episodes: list[Episode] | None = None

    @property
    def rate(self) -> float:
        """Steps (or updates) per second."""
        return self.count / self.seconds


def run_episodes(
    agent: FusionAgent,
    env: gym.Env,
    teacher: Teacher | None,
    kinds: tuple[str, ...],
    steps: int,
    seed: int = 0,
) -> Run:
    """Whole episodes of ``run_episode`` until at least ``steps`` env steps, as the simulator runs.

    Each step is on screen for the env's ``step_wait`` on a virtual clock; episode i is seeded
    ``seed + i``. The time covers resets, env steps, teacher, learning and the episode records.
    """
    step_wait = env.unwrapped.study.step_wait_ms / 1000.0
    episodes: list[Episode] = []
    done, t = 0, 0.0
    start = time.perf_counter()
    while done < steps:
        if teacher is not None:
            teacher.begin_episode(len(episodes))
        episode = Episode(env, agent, kinds=kinds)
        t = run_episode(episode, teacher, step_wait, t0=t, seed=seed + len(episodes))
        episodes.append(episode)
        done += len(episode.steps)
    return Run(done, time.perf_counter() - start, episodes)


def oracle_teacher(algorithm: str, env: str, seed: int = 0) -> Teacher | None:
    """The env's oracle at its default probability for the kinds ``algorithm`` learns from.

    None for an algorithm that learns from reward alone, as in the simulator.
    """
    kinds = ALGORITHMS[algorithm].kinds
    if not kinds:
        return None
    return make_teacher(make_oracle(env), kinds, seed=seed)


def algorithm_run(
    algorithm: str, env_name: str, steps: int, seed: int = 0, max_steps: int | None = None
) -> Run:
    """``algorithm`` at the thesis's defaults on ``env_name``, taught by the env's oracle."""
    env = make_env(env_name, max_steps=max_steps)
    agent = make_agent(algorithm, env_name, seed=seed)
    teacher = oracle_teacher(algorithm, env_name, seed=seed)
    run = run_episodes(agent, env, teacher, ALGORITHMS[algorithm].kinds, steps, seed=seed)
    env.close()
    return run


def interactions_per_step(run: Run) -> float:
    """Accepted feedback and advice per env step over the run's episodes."""
    episodes = run.episodes or []
    accepted = sum(ep.counts["feedback"] + ep.counts["advice"] for ep in episodes)
    return accepted / max(1, sum(len(ep.steps) for ep in episodes))


# -- credit assignment: a teacher that keeps every episode at its step limit ---------------------


class CoastingOracle:
    """Judges coasting good and pushing bad: the car stays in the valley until the step limit.

    The Mountain Car oracle teaches the car to reach the flag in about 150 steps, so no
    episode would last 5000 steps; this one keeps every episode exactly as long as its limit.
    """

    default_probability: ClassVar[float] = 1.0

    def advice(self, env: Any, state: Any) -> int:
        """Do not accelerate."""
        return NONE

    def feedback(self, env: Any, state: Any, action: int) -> int:
        """+1 for no acceleration, -1 for either push."""
        return 1 if int(action) == NONE else -1


def credit_run(length: int, steps: int, seed: int = 0) -> Run:
    """TAMER with uniform credit and feedback on every step, on episodes of ``length`` steps."""
    env = make_env("mountain_car", max_steps=length)
    agent = make_agent("tamer", "mountain_car", {"credit": {"rule": "uniform"}}, seed=seed)
    teacher = OracleTeacher(CoastingOracle(), "feedback", 1.0, delay=CREDIT_DELAY, seed=seed)
    run = run_episodes(agent, env, teacher, ("feedback",), max(steps, length), seed=seed)
    env.close()
    return run


def credited_per_feedback(run: Run) -> float:
    """Mean number of steps one accepted feedback event was credited to."""
    records = [r for ep in run.episodes or [] for r in ep.interactions if r.accepted]
    return sum(len(r.credited) for r in records) / max(1, len(records))


# -- measuring ----------------------------------------------------------------------------------


def best_runs(measures: dict[K, Callable[[], Run]], repeats: int) -> dict[K, Run]:
    """The fastest of ``repeats`` runs of each measure, the measures taken in turns."""
    best: dict[K, Run] = {}
    for _ in range(max(1, repeats)):
        for name, measure in measures.items():
            run = measure()
            if name not in best or run.rate > best[name].rate:
                best[name] = run
    return best


def _seconds_run(seconds_of: Callable[[int], float], steps: int) -> Callable[[], Run]:
    return lambda: Run(steps, seconds_of(steps))


def sarsa_rows(steps: int = 20_000, repeats: int = 3) -> list[Row]:
    """SARSA(lambda) steps/s: minimal numpy loop, TileCoding + SarsaLambda, the full agent."""
    names = {
        "minimal": "minimal numpy loop",
        "parts": "TileCoding + SarsaLambda, same loop",
        "agent": "make_agent('sarsa') in run_episode",
    }
    runs = best_runs(
        {
            "minimal": _seconds_run(minimal_sarsa, steps),
            "parts": _seconds_run(framework_sarsa, steps),
            "agent": lambda: algorithm_run("sarsa", "mountain_car", steps),
        },
        repeats,
    )
    minimal = runs["minimal"].rate
    return [
        {"name": names[key], "steps_per_s": run.rate, "relative": run.rate / minimal}
        for key, run in runs.items()
    ]


def algorithm_rows(steps: int = 20_000, repeats: int = 3) -> list[Row]:
    """Env steps/s of every linear algorithm on Mountain Car, beside the minimal SARSA loop."""
    measures = {"minimal": _seconds_run(minimal_sarsa, steps)}
    for name in LINEAR:
        measures[name] = lambda name=name: algorithm_run(name, "mountain_car", steps)
    runs = best_runs(measures, repeats)
    minimal = runs["minimal"].rate
    rows = [
        {
            "name": "SARSA(lambda), minimal numpy loop",
            "teacher": "",
            "interactions": None,
            "steps_per_s": minimal,
            "relative": 1.0,
        }
    ]
    for name in LINEAR:
        run = runs[name]
        rows.append(
            {
                "name": f"{name} ({ALGORITHMS[name].title})",
                "teacher": "+".join(ALGORITHMS[name].kinds) or "none",
                "interactions": interactions_per_step(run),
                "steps_per_s": run.rate,
                "relative": run.rate / minimal,
            }
        )
    return rows


def deep_rows(steps: int = 2_000, repeats: int = 3, max_steps: int | None = None) -> list[Row]:
    """Env steps/s of the deep algorithms on Lunar Lander (episodes cut at ``max_steps``)."""
    measures = {
        name: lambda name=name: algorithm_run(name, "lunar_lander", steps, max_steps=max_steps)
        for name in DEEP
    }
    runs = best_runs(measures, repeats)
    return [
        {
            "name": f"{name} ({ALGORITHMS[name].title})",
            "teacher": "+".join(ALGORITHMS[name].kinds) or "none",
            "interactions": interactions_per_step(runs[name]),
            "steps_per_s": runs[name].rate,
            "relative": None,
        }
        for name in DEEP
    ]


def dqn_update_rows(updates: int = 2_000, repeats: int = 3, warmup: int = 200) -> list[Row]:
    """Double DQN gradient updates/s of ``DoubleDQN.update`` beside plain torch loops."""

    def measure(make: Callable) -> Callable[[], Run]:
        def run() -> Run:
            rate = dqn_bench.updates_per_second(make, updates, warmup, seed=0)
            return Run(updates, updates / rate)

        return run

    runs = best_runs(
        {name: measure(make) for name, make in dqn_bench.IMPLEMENTATIONS.items()}, repeats
    )
    reference = runs[REFERENCE_PLAIN_DQN].rate
    return [
        {
            "name": name,
            "updates_per_s": run.rate,
            "us_per_update": 1e6 / run.rate,
            "relative": run.rate / reference,
        }
        for name, run in runs.items()
    ]


def credit_rows(
    steps: int = 20_000, repeats: int = 3, lengths: Sequence[int] = CREDIT_LENGTHS
) -> list[Row]:
    """TAMER steps/s with feedback on every step, per episode length (at least one episode each)."""
    runs = best_runs(
        {length: lambda length=length: credit_run(length, steps) for length in lengths}, repeats
    )
    reference = runs[lengths[0]].rate
    rows = []
    for length in lengths:
        run = runs[length]
        episodes = run.episodes or []
        rows.append(
            {
                "name": f"TAMER, uniform credit, {length}-step episodes",
                "length": length,
                "steps_per_episode": run.count / max(1, len(episodes)),
                "credited": credited_per_feedback(run),
                "steps_per_s": run.rate,
                "relative": run.rate / reference,
            }
        )
    return rows


# -- printing -----------------------------------------------------------------------------------

Column = tuple[str, str, str]
"""(row key, header, format spec)."""

STEPS = ("steps_per_s", "steps/s", ",.0f")


def print_table(title: str, rows: list[Row], columns: Sequence[Column]) -> None:
    """Prints ``rows`` under ``title``: the name, then one right-aligned column per key."""
    width = max(len("name"), *(len(str(row["name"])) for row in rows))
    cells = [
        [
            "" if row.get(key) is None or row.get(key) == "" else format(row[key], spec)
            for key, _, spec in columns
        ]
        for row in rows
    ]
    widths = [
        max(len(header), *(len(line[i]) for line in cells))
        for i, (_, header, _) in enumerate(columns)
    ]
    print(f"\n{title}")
    print(
        f"{'':<{width}}  "
        + "  ".join(f"{h:>{w}}" for (_, h, _), w in zip(columns, widths, strict=True))
    )
    for row, line in zip(rows, cells, strict=True):
        print(
            f"{row['name']:<{width}}  "
            + "  ".join(f"{c:>{w}}" for c, w in zip(line, widths, strict=True))
        )


def sections(text: str) -> tuple[str, ...]:
    """The comma-separated section names of ``--only``, checked."""
    chosen = tuple(part.strip() for part in text.split(",") if part.strip())
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown or not chosen:
        raise argparse.ArgumentTypeError(
            f"unknown section(s) {', '.join(unknown) or '(none given)'}; choose from "
            f"{','.join(SECTIONS)}"
        )
    return chosen


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line: budgets, repeats and sections."""
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        epilog="A loaded machine lowers every rate: compare rows within one run.",
    )
    parser.add_argument(
        "--steps", type=int, default=20_000, help="env steps per Mountain Car measurement"
    )
    parser.add_argument(
        "--deep-steps",
        type=int,
        default=2_000,
        help="env steps per Lunar Lander measurement, and timed Double DQN updates",
    )
    parser.add_argument("--repeats", type=int, default=3, help="measurements, best one kept")
    parser.add_argument(
        "--only",
        type=sections,
        default=SECTIONS,
        metavar=",".join(SECTIONS),
        help="sections to run, comma-separated (default: all)",
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    """Measures the chosen sections and prints one table each."""
    args = parse_args(argv)
    print(f"best of {args.repeats}, torch threads {torch.get_num_threads()}, seed 0")
    if "sarsa" in args.only:
        print_table(
            f"SARSA(lambda), tile coding, Mountain Car, {args.steps} steps (target: >= 0.50)",
            sarsa_rows(args.steps, args.repeats),
            [STEPS, ("relative", "vs minimal", ".2f")],
        )
    if "algorithms" in args.only:
        print_table(
            f"Linear algorithms, Mountain Car, thesis defaults, oracle teacher, {args.steps} steps",
            algorithm_rows(args.steps, args.repeats),
            [
                ("teacher", "teacher", ""),
                ("interactions", "interactions/step", ".3f"),
                STEPS,
                ("relative", "vs minimal", ".2f"),
            ],
        )
    if "deep" in args.only:
        print_table(
            f"Deep algorithms, Lunar Lander, oracle teacher, {args.deep_steps} steps",
            deep_rows(args.deep_steps, args.repeats),
            [("teacher", "teacher", ""), ("interactions", "interactions/step", ".3f"), STEPS],
        )
        print_table(
            f"Double DQN gradient updates, Lunar Lander's size, {args.deep_steps} updates",
            dqn_update_rows(args.deep_steps, args.repeats),
            [
                ("updates_per_s", "updates/s", ",.0f"),
                ("us_per_update", "us/update", ",.0f"),
                ("relative", "vs plain fused", ".2f"),
            ],
        )
    if "credit" in args.only:
        print_table(
            f"Credit assignment, Mountain Car, feedback every step {CREDIT_DELAY} s late",
            credit_rows(args.steps, args.repeats),
            [
                ("length", "max steps", "d"),
                ("steps_per_episode", "steps/episode", ".0f"),
                ("credited", "steps/feedback", ".1f"),
                STEPS,
                ("relative", f"vs {CREDIT_LENGTHS[0]}", ".2f"),
            ],
        )


if __name__ == "__main__":
    main()
