"""Coachable's Double DQN against stable-baselines3's DQN on LunarLander-v3, same budget and seeds.

For each seed both are trained for the same number of environment steps on gymnasium's
LunarLander-v3 with the thesis's network and hyperparameters (5.3.3: hidden 150/120, Adam 1e-3,
batch 64, gamma 0.99, Q' copied every 25 steps), the same replay size, the same warm-up and the
same linear epsilon schedule, then each is evaluated greedily on the same evaluation episodes.
The table gives mean ± std evaluation return, the share of evaluation episodes that reach 200
(Lunar Lander's "solved" return), training wall time and environment steps per second.

    python benchmarks/dqn_vs_sb3.py                       # 100k steps, seed 0
    python benchmarks/dqn_vs_sb3.py --seeds 0 1 --zoo     # also SB3 with rl-baselines3-zoo's config

stable-baselines3 comes with the ``bench`` extra (``pip install -e .[bench]``). Both train on one
torch thread. What still differs between the two configurations is listed under the table.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

# The repo root first: run as a script, this folder would otherwise come first and its agents.py
# would shadow the agents package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.learners.dqn import DoubleDQN  # noqa: E402
from benchmarks.dqn import (  # noqa: E402
    BATCH,
    GAMMA,
    HIDDEN,
    LR,
    N_ACTIONS,
    N_INPUTS,
    TARGET_UPDATE,
    evaluate,
    linear_epsilon,
)

ENV_ID = "LunarLander-v3"
MEMORY_SIZE = 50_000
LEARNING_STARTS = 64  # random actions before this step, as SB3's warm-up does
SOLVED_RETURN = 200.0
EVAL_SEED_OFFSET = 10_000  # evaluation episodes start from other seeds than training
LOSS = "huber"  # SB3's DQN always uses smooth L1, which is the Huber loss with delta 1

# rl-baselines3-zoo's tuned DQN for LunarLander (hyperparams/dqn.yml), the source of the 154 ± 79
# its benchmark reports at 100k steps; only run with --zoo, as a reference point.
ZOO_KWARGS: dict[str, Any] = {
    "learning_rate": 6.3e-4,
    "batch_size": 128,
    "buffer_size": 50_000,
    "learning_starts": 0,
    "gamma": 0.99,
    "target_update_interval": 250,
    "train_freq": 4,
    "gradient_steps": -1,
    "exploration_fraction": 0.12,
    "exploration_final_eps": 0.1,
    "policy_kwargs": {"net_arch": [256, 256]},
}

REMAINING_DIFFERENCES = (
    "SB3's DQN is plain DQN: its target takes max_a Q'(s', a); ours is Double DQN, "
    "Q'(s', argmax_a Q(s', a)).",
    "Q' copy: SB3 counts environment steps (every 25th, warm-up included), ours gradient steps "
    "(every 25th); same period, phase shifted by 64 steps.",
    "Replay sampling: SB3 draws a batch with replacement, ours without.",
    "Adam: the same algorithm and defaults (eps 1e-8); ours uses torch's fused kernel, SB3 the "
    "default one (speed only).",
    "SB3 steps a DummyVecEnv with a Monitor wrapper (its normal path); ours steps the env itself.",
    "Initial weights: the same distribution, U(+-1/sqrt(fan_in)), drawn from different generators.",
    "Random numbers: ours from numpy Generators made from the seed, SB3 from the global numpy and "
    "torch RNGs it seeds itself.",
)


@dataclass(frozen=True)
class Schedule:
    """Budget and exploration shared by every implementation."""

    steps: int
    eps_start: float
    eps_end: float
    eps_fraction: float


@dataclass(frozen=True)
class Run:
    """One training run of one implementation and its greedy evaluation."""

    name: str
    seed: int
    train_time: float
    steps: int
    gradient_steps: int
    training_episodes: int
    eval_returns: list[float]


class SB3QValues:
    """SB3 DQN's Q-network behind the ``values(obs)`` that ``benchmarks.dqn.evaluate`` calls."""

    def __init__(self, model: Any) -> None:
        self.q_net = model.q_net
        self.q_net.set_training_mode(False)

    def values(self, obs: np.ndarray) -> np.ndarray:
        """Q(obs, .) of SB3's online network; its argmax is SB3's deterministic action."""
        with torch.no_grad():
            return self.q_net(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0].numpy()


def train_ours(seed: int, schedule: Schedule) -> tuple[DoubleDQN, float, int]:
    """Train DoubleDQN; returns it, the training wall time and the finished episodes."""
    env = gym.make(ENV_ID)
    # SB3 trains once it holds *more* than learning_starts transitions: one more here makes the
    # number of gradient steps the same.
    dqn = DoubleDQN(
        N_INPUTS,
        N_ACTIONS,
        lr=LR,
        gamma=GAMMA,
        batch_size=BATCH,
        memory_size=MEMORY_SIZE,
        target_update=TARGET_UPDATE,
        learning_starts=LEARNING_STARTS + 1,
        hidden=HIDDEN,
        seed=seed,
        loss=LOSS,
    )
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    episodes = 0
    start = time.perf_counter()
    for step in range(schedule.steps):
        eps = linear_epsilon(
            step, schedule.steps, schedule.eps_start, schedule.eps_end, schedule.eps_fraction
        )
        if step < LEARNING_STARTS or rng.random() < eps:
            action = int(rng.integers(N_ACTIONS))
        else:
            action = int(np.argmax(dqn.values(obs)))
        obs_next, reward, terminated, truncated, _ = env.step(action)
        # Only a real termination stops bootstrapping; a time-limit cut does not.
        dqn.update(obs, action, float(reward), obs_next, None, terminated)
        if terminated or truncated:
            episodes += 1
            obs, _ = env.reset()
        else:
            obs = obs_next
    train_time = time.perf_counter() - start
    env.close()
    return dqn, train_time, episodes


def sb3_kwargs(seed: int, schedule: Schedule) -> dict[str, Any]:
    """SB3 DQN's arguments for the configuration of :func:`train_ours`."""
    return {
        "policy_kwargs": {"net_arch": list(HIDDEN)},
        "learning_rate": LR,
        "batch_size": BATCH,
        "gamma": GAMMA,
        "target_update_interval": TARGET_UPDATE,
        "buffer_size": MEMORY_SIZE,
        "learning_starts": LEARNING_STARTS,
        "train_freq": 1,
        "gradient_steps": 1,
        "exploration_fraction": schedule.eps_fraction,
        "exploration_initial_eps": schedule.eps_start,
        "exploration_final_eps": schedule.eps_end,
        # SB3 clips the gradient norm at 10 by default; ours does not clip.
        "max_grad_norm": float("inf"),
        "device": "cpu",
        "seed": seed,
    }


def train_sb3(seed: int, schedule: Schedule, kwargs: dict[str, Any]) -> tuple[Any, float, int]:
    """Train SB3's DQN with ``kwargs``; returns it, the training wall time and finished episodes."""
    from stable_baselines3 import DQN

    env = gym.make(ENV_ID)
    model = DQN("MlpPolicy", env, verbose=0, **kwargs)
    start = time.perf_counter()
    model.learn(total_timesteps=schedule.steps, progress_bar=False)
    train_time = time.perf_counter() - start
    model.get_env().close()
    return model, train_time, model._episode_num


def run_seed(seed: int, schedule: Schedule, eval_episodes: int, zoo: bool) -> list[Run]:
    """Train and evaluate every implementation for one seed."""
    eval_seed = EVAL_SEED_OFFSET + seed
    runs = []
    dqn, train_time, episodes = train_ours(seed, schedule)
    runs.append(
        Run(
            "coachable DoubleDQN",
            seed,
            train_time,
            schedule.steps,
            dqn.n_gradient_steps,
            episodes,
            evaluate(dqn, eval_episodes, eval_seed),
        )
    )
    configs = [("SB3 DQN, same config", sb3_kwargs(seed, schedule))]
    if zoo:
        configs.append(
            ("SB3 DQN, zoo config", {**copy.deepcopy(ZOO_KWARGS), "device": "cpu", "seed": seed})
        )
    for name, kwargs in configs:
        model, train_time, episodes = train_sb3(seed, schedule, kwargs)
        runs.append(
            Run(
                name,
                seed,
                train_time,
                schedule.steps,
                model._n_updates,
                episodes,
                evaluate(SB3QValues(model), eval_episodes, eval_seed),
            )
        )
    return runs


def mean_std(values: list[float]) -> str:
    """``mean ± std`` (population std, as rl-baselines3-zoo reports it)."""
    return f"{np.mean(values):7.1f} ± {np.std(values):5.1f}"


def row(
    label: str, name: str, returns: list[float], train_time: float, steps: int, extra: str
) -> str:
    """One line of the table."""
    solved = np.mean(np.asarray(returns) >= SOLVED_RETURN)
    return (
        f"{label:>5}  {name:22} {mean_std(returns):>15} {solved:>7.0%} "
        f"{train_time:>10.1f} {steps / train_time:>10.0f} {extra}"
    )


def print_table(runs: list[Run], schedule: Schedule, eval_episodes: int) -> None:
    """The side-by-side table, one line per seed and implementation, then the seeds pooled."""
    import stable_baselines3

    seeds = sorted({run.seed for run in runs})
    print(
        f"\n{ENV_ID}: {schedule.steps} env steps per run, seeds {seeds}, {eval_episodes} greedy "
        f"evaluation episodes per run (env seeds {EVAL_SEED_OFFSET}+seed+i)"
    )
    print(
        f"torch {torch.__version__} on {torch.get_num_threads()} thread, stable-baselines3 "
        f"{stable_baselines3.__version__}, gymnasium {gym.__version__}; loss {LOSS}; "
        f"epsilon {schedule.eps_start} -> {schedule.eps_end} over {schedule.eps_fraction:.0%} of "
        f"the steps after {LEARNING_STARTS} random steps"
    )
    print(
        f"hidden {HIDDEN}, Adam {LR}, batch {BATCH}, gamma {GAMMA}, Q' every {TARGET_UPDATE}, "
        f"replay {MEMORY_SIZE}, 1 gradient step per env step, no gradient clipping"
    )
    print(f"success = evaluation return >= {SOLVED_RETURN:.0f}; wall time = training only\n")
    header = f"{'seed':>5}  {'implementation':22} {'eval return':>15} {'success':>7} "
    print(header + f"{'train (s)':>10} {'env st/s':>10} {'grad steps':>10} {'train eps':>9}")
    for run in runs:
        extra = f"{run.gradient_steps:>10} {run.training_episodes:>9}"
        print(row(str(run.seed), run.name, run.eval_returns, run.train_time, run.steps, extra))
    if len(seeds) > 1:
        print()
        for name in dict.fromkeys(run.name for run in runs):
            mine = [run for run in runs if run.name == name]
            returns = [r for run in mine for r in run.eval_returns]
            train_time = statistics.fmean(run.train_time for run in mine)
            per_seed = ", ".join(f"{np.mean(run.eval_returns):.0f}" for run in mine)
            print(row("all", name, returns, train_time, mine[0].steps, f"  seed means {per_seed}"))
        print("('all' pools the evaluation episodes of every seed; time is the mean per run)")
    print("\nDifferences left between our DoubleDQN and SB3's DQN in the same config:")
    for difference in REMAINING_DIFFERENCES:
        print(f"- {difference}")


def main(argv: list[str] | None = None) -> None:
    """Parse the command line, train and evaluate every implementation, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--steps", type=int, default=100_000, help="env steps of every training run"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds")
    parser.add_argument(
        "--eval-episodes", type=int, default=20, help="greedy evaluation episodes per run"
    )
    parser.add_argument("--eps-start", type=float, default=0.5, help="initial epsilon (thesis)")
    parser.add_argument("--eps-end", type=float, default=0.0, help="final epsilon (thesis)")
    parser.add_argument(
        "--eps-fraction", type=float, default=1.0, help="fraction of the steps epsilon decays over"
    )
    parser.add_argument(
        "--zoo",
        action="store_true",
        help="also train SB3 with rl-baselines3-zoo's LunarLander config",
    )
    args = parser.parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        parser.exit(2, "stable-baselines3 is missing: pip install -e '.[bench]'\n")
    torch.set_num_threads(1)
    schedule = Schedule(args.steps, args.eps_start, args.eps_end, args.eps_fraction)
    runs = []
    for seed in args.seeds:
        runs.extend(run_seed(seed, schedule, args.eval_episodes, args.zoo))
        print(f"seed {seed} done", file=sys.stderr, flush=True)
    print_table(runs, schedule, args.eval_episodes)


if __name__ == "__main__":
    main()
