"""Coachable's Double DQN against stable-baselines3's DQN on LunarLander-v3, same budget and seeds.

For each seed both are trained for the same number of environment steps on gymnasium's
LunarLander-v3 with one configuration, the same network on both sides, then each is evaluated
greedily on the same evaluation episodes. The runs alternate (for seed 0 ours first, for seed 1
SB3 first, ...) so that a machine that gets busier or quieter affects both alike.

``--config zoo`` (the default) is rl-baselines3-zoo's tuned DQN for LunarLander-v3
(hyperparams/dqn.yml; its benchmark reports 154 ± 79 at 100k steps), stable-baselines3's defaults
for everything the zoo leaves out (initial epsilon 1, gradient norm clipped at 10, Huber loss).
``--config thesis`` is the thesis's setting for the live studies (5.3.3: hidden 150/120, Adam
1e-3, batch 64, gamma 0.99, Q' every 25 steps, epsilon 0.5 -> 0) on both sides.

The table gives the evaluation return per seed, mean ± std over the pooled evaluation episodes
(as the zoo reports it) and over the seed means, the share of evaluation episodes that reach 200
(Lunar Lander's "solved" return), training wall time and environment steps per second.

    python benchmarks/dqn_vs_sb3.py --seeds 0 1 2          # zoo config, 100k steps
    python benchmarks/dqn_vs_sb3.py --config thesis --seeds 0

stable-baselines3 comes with the ``bench`` extra (``pip install -e .[bench]``). Both train on one
torch thread. What still differs between the two implementations is listed under the table.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

# The repo root first: run as a script, this folder would otherwise come first and its agents.py
# would shadow the agents package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.learners.dqn import DoubleDQN  # noqa: E402
from benchmarks.dqn import evaluate, linear_epsilon  # noqa: E402

ENV_ID = "LunarLander-v3"
N_INPUTS, N_ACTIONS = 8, 4
SOLVED_RETURN = 200.0
EVAL_SEED_OFFSET = 10_000  # evaluation episodes start from other seeds than training


@dataclass(frozen=True)
class Config:
    """One DQN configuration, in stable-baselines3's terms, that both sides train with."""

    hidden: tuple[int, ...]
    learning_rate: float
    batch_size: int
    buffer_size: int
    learning_starts: int
    """Random actions before this env step; SB3 trains once it has taken more steps."""
    gamma: float
    target_update_interval: int
    """Q' = Q every this many env steps (both count env steps, warm-up included)."""
    train_freq: int
    gradient_steps: int
    """Gradient steps per training; -1: as many as env steps since the last (train_freq)."""
    exploration_initial_eps: float
    exploration_final_eps: float
    exploration_fraction: float
    max_grad_norm: float | None
    """None: no clipping."""


CONFIGS = {
    # rl-baselines3-zoo hyperparams/dqn.yml, LunarLander-v3: n_timesteps 1e5, policy MlpPolicy.
    "zoo": Config(
        hidden=(256, 256),
        learning_rate=6.3e-4,
        batch_size=128,
        buffer_size=50_000,
        learning_starts=0,
        gamma=0.99,
        target_update_interval=250,
        train_freq=4,
        gradient_steps=-1,
        exploration_initial_eps=1.0,  # SB3's default
        exploration_final_eps=0.1,
        exploration_fraction=0.12,
        max_grad_norm=10.0,  # SB3's default
    ),
    # Thesis 5.3.3, the live studies' defaults, with a replay memory of 50k and 64 random steps.
    "thesis": Config(
        hidden=(150, 120),
        learning_rate=1e-3,
        batch_size=64,
        buffer_size=50_000,
        learning_starts=64,
        gamma=0.99,
        target_update_interval=25,
        train_freq=1,
        gradient_steps=1,
        exploration_initial_eps=0.5,
        exploration_final_eps=0.0,
        exploration_fraction=1.0,
        max_grad_norm=None,
    ),
}

LOSS = "huber"  # SB3's DQN always uses smooth L1, which is the Huber loss with delta 1

REMAINING_DIFFERENCES = (
    "SB3's DQN is plain DQN: its target takes max_a Q'(s', a); ours is Double DQN, "
    "Q'(s', argmax_a Q(s', a)).",
    "First gradient step: SB3 trains as soon as it has more than learning_starts transitions "
    "(with learning_starts 0, a batch drawn with replacement from the first 4); ours once the "
    "memory holds learning_starts transitions and at least a batch.",
    "Replay sampling: SB3 draws a batch with replacement, ours without.",
    "Adam: the same algorithm and defaults (eps 1e-8); ours uses torch's fused kernel, SB3 the "
    "default one (speed only).",
    "SB3 steps a DummyVecEnv with a Monitor wrapper (its normal path); ours steps the env itself.",
    "Initial weights: the same distribution, U(+-1/sqrt(fan_in)), drawn from different generators.",
    "Random numbers: ours from numpy Generators made from the seed, SB3 from the global numpy and "
    "torch RNGs it seeds itself.",
)


@dataclass(frozen=True)
class Run:
    """One training run of one implementation and its greedy evaluation."""

    name: str
    seed: int
    train_time: float
    cpu_time: float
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


def coachable_dqn(config: Config, seed: int) -> DoubleDQN:
    """Our Double DQN with ``config``'s settings."""
    return DoubleDQN(
        N_INPUTS,
        N_ACTIONS,
        lr=config.learning_rate,
        gamma=config.gamma,
        batch_size=config.batch_size,
        memory_size=config.buffer_size,
        target_update=config.target_update_interval,
        # SB3 trains once it holds *more* than learning_starts transitions.
        learning_starts=max(config.batch_size, config.learning_starts + 1),
        train_every=config.train_freq,
        gradient_steps=config.train_freq if config.gradient_steps < 0 else config.gradient_steps,
        max_grad_norm=config.max_grad_norm,
        hidden=config.hidden,
        seed=seed,
        loss=LOSS,
    )


def train_ours(config: Config, seed: int, steps: int) -> tuple[DoubleDQN, float, float, int]:
    """Train DoubleDQN; returns it, the training wall and CPU time and the finished episodes."""
    env = gym.make(ENV_ID)
    dqn = coachable_dqn(config, seed)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    episodes = 0
    start, cpu_start = time.perf_counter(), time.process_time()
    for step in range(steps):
        eps = linear_epsilon(
            step,
            steps,
            config.exploration_initial_eps,
            config.exploration_final_eps,
            config.exploration_fraction,
        )
        if step < config.learning_starts or rng.random() < eps:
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
    train_time, cpu_time = time.perf_counter() - start, time.process_time() - cpu_start
    env.close()
    return dqn, train_time, cpu_time, episodes


def sb3_kwargs(config: Config, seed: int) -> dict[str, Any]:
    """SB3 DQN's arguments for ``config``."""
    kwargs = asdict(config)
    hidden = kwargs.pop("hidden")
    if kwargs["max_grad_norm"] is None:
        kwargs["max_grad_norm"] = float("inf")
    return {
        **kwargs,
        "policy_kwargs": {"net_arch": list(hidden)},
        "device": "cpu",
        "seed": seed,
    }


def train_sb3(config: Config, seed: int, steps: int) -> tuple[Any, float, float, int]:
    """Train SB3's DQN; returns it, the training wall and CPU time and the finished episodes."""
    from stable_baselines3 import DQN

    env = gym.make(ENV_ID)
    model = DQN("MlpPolicy", env, verbose=0, **sb3_kwargs(config, seed))
    start, cpu_start = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps, progress_bar=False)
    train_time, cpu_time = time.perf_counter() - start, time.process_time() - cpu_start
    model.get_env().close()
    return model, train_time, cpu_time, model._episode_num


def run_ours(config: Config, seed: int, steps: int, eval_episodes: int) -> Run:
    """Train and evaluate our Double DQN for one seed."""
    dqn, train_time, cpu_time, episodes = train_ours(config, seed, steps)
    returns = evaluate(dqn, eval_episodes, EVAL_SEED_OFFSET + seed)
    name = "coachable DoubleDQN"
    return Run(name, seed, train_time, cpu_time, steps, dqn.n_gradient_steps, episodes, returns)


def run_sb3(config: Config, seed: int, steps: int, eval_episodes: int) -> Run:
    """Train and evaluate SB3's DQN for one seed."""
    model, train_time, cpu_time, episodes = train_sb3(config, seed, steps)
    returns = evaluate(SB3QValues(model), eval_episodes, EVAL_SEED_OFFSET + seed)
    n_updates = model._n_updates
    return Run("SB3 DQN", seed, train_time, cpu_time, steps, n_updates, episodes, returns)


def mean_std(values: list[float]) -> str:
    """``mean ± std`` (population std, as rl-baselines3-zoo reports it)."""
    return f"{np.mean(values):7.1f} ± {np.std(values):5.1f}"


def row(
    label: str, run_name: str, returns: list[float], times: tuple[float, float], steps: int
) -> str:
    """The first columns of one line of the table; ``times`` are training wall and CPU time."""
    solved = np.mean(np.asarray(returns) >= SOLVED_RETURN)
    wall, cpu = times
    return (
        f"{label:>5}  {run_name:20} {mean_std(returns):>15} {solved:>7.0%} "
        f"{wall:>10.1f} {cpu:>8.1f} {steps / wall:>9.0f}"
    )


def print_table(runs: list[Run], name: str, config: Config, eval_episodes: int) -> None:
    """The side-by-side table, one line per seed and implementation, then the seeds together."""
    import stable_baselines3

    seeds = sorted({run.seed for run in runs})
    steps = runs[0].steps
    print(
        f"\n{ENV_ID}: {steps} env steps per run, seeds {seeds}, {eval_episodes} greedy "
        f"evaluation episodes per run (env seeds {EVAL_SEED_OFFSET}+seed+i)"
    )
    print(
        f"torch {torch.__version__} on {torch.get_num_threads()} thread, stable-baselines3 "
        f"{stable_baselines3.__version__}, gymnasium {gym.__version__}; loss {LOSS}"
    )
    print(f"config {name}: " + ", ".join(f"{k} {v}" for k, v in asdict(config).items()))
    print(
        f"success = evaluation return >= {SOLVED_RETURN:.0f}; times are training only (wall "
        "clock, and CPU time of the process); env st/s = steps per wall-clock second\n"
    )
    header = f"{'seed':>5}  {'implementation':20} {'eval return':>15} {'success':>7} "
    print(
        header + f"{'wall (s)':>10} {'CPU (s)':>8} {'env st/s':>9} {'grad steps':>10} "
        f"{'train eps':>9}"
    )
    for run in runs:
        times = (run.train_time, run.cpu_time)
        line = row(str(run.seed), run.name, run.eval_returns, times, run.steps)
        print(f"{line} {run.gradient_steps:>10} {run.training_episodes:>9}")
    if len(seeds) > 1:
        print()
        for impl in dict.fromkeys(run.name for run in runs):
            mine = [run for run in runs if run.name == impl]
            returns = [r for run in mine for r in run.eval_returns]
            times = (
                statistics.fmean(run.train_time for run in mine),
                statistics.fmean(run.cpu_time for run in mine),
            )
            means = [float(np.mean(run.eval_returns)) for run in mine]
            per_seed = ", ".join(f"{m:.1f}" for m in means)
            print(
                f"{row('all', impl, returns, times, steps)}  seed means {per_seed}: "
                f"{statistics.fmean(means):.1f} ± {statistics.stdev(means):.1f} (sd over seeds)"
            )
        print("('all' pools the evaluation episodes of every seed; time is the mean per run)")
    print("\nDifferences left between our DoubleDQN and SB3's DQN in the same config:")
    for difference in REMAINING_DIFFERENCES:
        print(f"- {difference}")


def main(argv: list[str] | None = None) -> None:
    """Parse the command line, train and evaluate both implementations, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--config", choices=sorted(CONFIGS), default="zoo", help="hyperparameters of both sides"
    )
    parser.add_argument(
        "--steps", type=int, default=100_000, help="env steps of every training run"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds")
    parser.add_argument(
        "--eval-episodes", type=int, default=20, help="greedy evaluation episodes per run"
    )
    parser.add_argument(
        "--only", choices=["ours", "sb3"], help="train one implementation only (for debugging)"
    )
    args = parser.parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        parser.exit(2, "stable-baselines3 is missing: pip install -e '.[bench]'\n")
    torch.set_num_threads(1)
    config = CONFIGS[args.config]
    runs = []
    for i, seed in enumerate(args.seeds):
        order = [("ours", run_ours), ("sb3", run_sb3)]
        for key, run in order if i % 2 == 0 else order[::-1]:
            if args.only in (None, key):
                runs.append(run(config, seed, args.steps, args.eval_episodes))
                done = runs[-1]
                print(
                    f"seed {seed} {done.name}: eval {np.mean(done.eval_returns):.1f}, "
                    f"{done.train_time:.0f} s wall, {done.cpu_time:.0f} s CPU",
                    file=sys.stderr,
                    flush=True,
                )
    print_table(runs, args.config, config, args.eval_episodes)


if __name__ == "__main__":
    main()
