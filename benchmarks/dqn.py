"""Double DQN speed, side by side with a minimal plain-torch loop, and an optional Lunar Lander run.

Throughput: gradient updates per second of ``DoubleDQN.update`` fed random transitions of Lunar
Lander's size (8 inputs, 4 actions, batch 64, hidden 150/120) against the same algorithm written
as a bare torch loop, once with torch's default Adam and once with the fused Adam the learner uses.
Each update stores one transition, samples a batch and takes one Adam step; Q' is copied every 25
steps.

    python benchmarks/dqn.py                    # throughput table, 1 and 2 torch threads
    python benchmarks/dqn.py --lunar 20000      # also train on LunarLander-v3 and evaluate
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from torch import nn

# The repo root first: run as a script, this folder would otherwise come first and its agents.py
# would shadow the agents package.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.learners.dqn import DoubleDQN  # noqa: E402

N_INPUTS, N_ACTIONS, BATCH, HIDDEN, LR, GAMMA, TARGET_UPDATE = 8, 4, 64, (150, 120), 1e-3, 0.99, 25


def random_transitions(n: int, seed: int) -> list[tuple]:
    """``n`` random (phi, action, reward, phi_next, terminal) of Lunar Lander's size."""
    rng = np.random.default_rng(seed)
    phi = rng.normal(size=(n + 1, N_INPUTS)).astype(np.float32)
    actions = rng.integers(N_ACTIONS, size=n)
    rewards = rng.normal(size=n)
    terminal = rng.random(n) < 0.01
    return [
        (phi[i], int(actions[i]), float(rewards[i]), phi[i + 1], bool(terminal[i]))
        for i in range(n)
    ]


class PlainDoubleDQN:
    """The same Double DQN as a bare torch loop: numpy ring buffer, two nn.Sequential, Adam."""

    def __init__(self, seed: int, memory_size: int = 50_000, fused: bool = False) -> None:
        torch.manual_seed(seed)
        self.q = self._mlp()
        self.q_target = self._mlp()
        self.q_target.load_state_dict(self.q.state_dict())
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=LR, fused=fused or None)
        self.rng = np.random.default_rng(seed)
        self.phi = np.zeros((memory_size, N_INPUTS), np.float32)
        self.phi_next = np.zeros((memory_size, N_INPUTS), np.float32)
        self.action = np.zeros(memory_size, np.int64)
        self.reward = np.zeros(memory_size, np.float32)
        self.done = np.zeros(memory_size, np.float32)
        self.capacity, self.next, self.size, self.steps = memory_size, 0, 0, 0

    @staticmethod
    def _mlp() -> nn.Sequential:
        return nn.Sequential(
            nn.Linear(N_INPUTS, HIDDEN[0]),
            nn.ReLU(),
            nn.Linear(HIDDEN[0], HIDDEN[1]),
            nn.ReLU(),
            nn.Linear(HIDDEN[1], N_ACTIONS),
        )

    def update(self, phi, action, reward, phi_next, terminal) -> None:
        """Store one transition and take one gradient step once a batch is stored."""
        i = self.next
        self.phi[i], self.action[i], self.reward[i] = phi, action, reward
        self.phi_next[i], self.done[i] = phi_next, terminal
        self.next, self.size = (i + 1) % self.capacity, min(self.size + 1, self.capacity)
        if self.size < BATCH:
            return
        idx = self.rng.choice(self.size, BATCH, replace=False)
        s, s2 = torch.from_numpy(self.phi[idx]), torch.from_numpy(self.phi_next[idx])
        a = torch.from_numpy(self.action[idx]).unsqueeze(1)
        r, d = torch.from_numpy(self.reward[idx]), torch.from_numpy(self.done[idx])
        with torch.no_grad():
            best = self.q(s2).argmax(1, keepdim=True)
            target = r + GAMMA * (1 - d) * self.q_target(s2).gather(1, best).squeeze(1)
        loss = nn.functional.mse_loss(self.q(s).gather(1, a).squeeze(1), target)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.steps += 1
        if self.steps % TARGET_UPDATE == 0:
            self.q_target.load_state_dict(self.q.state_dict())


def coachable_update(seed: int) -> Callable[[tuple], None]:
    dqn = DoubleDQN(N_INPUTS, N_ACTIONS, lr=LR, gamma=GAMMA, batch_size=BATCH, seed=seed)
    return lambda t: dqn.update(t[0], t[1], t[2], t[3], None, t[4])


def plain_update(fused: bool) -> Callable[[int], Callable[[tuple], None]]:
    def make(seed: int) -> Callable[[tuple], None]:
        plain = PlainDoubleDQN(seed, fused=fused)
        return lambda t: plain.update(*t)

    return make


IMPLEMENTATIONS = {
    "coachable DoubleDQN.update": coachable_update,
    "plain torch loop, Adam": plain_update(fused=False),
    "plain torch loop, fused Adam": plain_update(fused=True),
}


def updates_per_second(make: Callable, n_updates: int, warmup: int, seed: int) -> float:
    """Gradient updates per second after filling the memory and ``warmup`` untimed updates."""
    data = random_transitions(BATCH + warmup + n_updates, seed)
    update = make(seed)
    for t in data[: BATCH + warmup]:
        update(t)
    start = time.perf_counter()
    for t in data[BATCH + warmup :]:
        update(t)
    return n_updates / (time.perf_counter() - start)


def throughput(args: argparse.Namespace) -> None:
    """Print the side-by-side table of updates per second."""
    print(f"Double DQN updates/s: {N_INPUTS} inputs, {N_ACTIONS} actions, batch {BATCH}, ", end="")
    print(f"hidden {HIDDEN}, {args.updates} updates, median of {args.repeats} runs")
    print(f"{'implementation':32} {'threads':>7} {'updates/s':>10} {'us/update':>10}")
    for threads in args.threads:
        torch.set_num_threads(threads)
        rates: dict[str, list[float]] = {name: [] for name in IMPLEMENTATIONS}
        for repeat in range(args.repeats):  # interleaved, so a busy machine hurts all alike
            for name, make in IMPLEMENTATIONS.items():
                rates[name].append(updates_per_second(make, args.updates, 200, args.seed + repeat))
        for name, runs in rates.items():
            rate = statistics.median(runs)
            print(f"{name:32} {threads:>7} {rate:>10.0f} {1e6 / rate:>10.0f}")


def linear_epsilon(step: int, total: int, start: float, end: float, fraction: float) -> float:
    """Epsilon falling linearly from ``start`` to ``end`` over the first ``fraction`` of steps."""
    progress = min(1.0, step / max(1.0, fraction * total))
    return start + progress * (end - start)


def evaluate(dqn: DoubleDQN, episodes: int, seed: int) -> list[float]:
    """Returns of greedy episodes on fresh LunarLander-v3 environments."""
    import gymnasium as gym

    from agents.evaluation import greedy_returns

    env = gym.make("LunarLander-v3")
    try:
        return greedy_returns(dqn, env, episodes, seed)
    finally:
        env.close()


def lunar(args: argparse.Namespace) -> None:
    """Train DoubleDQN on LunarLander-v3 for ``args.lunar`` steps, then evaluate it greedily."""
    import gymnasium as gym

    torch.set_num_threads(args.threads[0])
    env = gym.make("LunarLander-v3")
    dqn = DoubleDQN(N_INPUTS, N_ACTIONS, lr=LR, gamma=GAMMA, batch_size=BATCH, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    obs, _ = env.reset(seed=args.seed)
    returns, episode_return = [], 0.0
    start = time.perf_counter()
    for step in range(args.lunar):
        eps = linear_epsilon(step, args.lunar, args.eps_start, args.eps_end, args.eps_fraction)
        if rng.random() < eps:
            action = int(rng.integers(N_ACTIONS))
        else:
            action = int(np.argmax(dqn.values(obs)))
        obs_next, reward, terminated, truncated, _ = env.step(action)
        # Only a real termination stops bootstrapping; a time-limit cut does not.
        dqn.update(obs, action, float(reward), obs_next, None, terminated)
        episode_return += float(reward)
        if terminated or truncated:
            returns.append(episode_return)
            episode_return = 0.0
            obs, _ = env.reset()
        else:
            obs = obs_next
    train_time = time.perf_counter() - start
    env.close()
    start = time.perf_counter()
    evaluation = evaluate(dqn, args.eval_episodes, seed=args.seed + 10_000)
    eval_time = time.perf_counter() - start
    last = returns[-10:] or [float("nan")]
    print(f"\nLunarLander-v3, DoubleDQN, {args.lunar} steps, seed {args.seed}, ", end="")
    print(f"epsilon {args.eps_start} -> {args.eps_end} over {args.eps_fraction:.0%} of the steps")
    print(f"{'training episodes':32} {len(returns):>10}")
    print(f"{'mean return, last 10 training':32} {np.mean(last):>10.1f}")
    print(f"{'gradient steps':32} {dqn.n_gradient_steps:>10}")
    print(f"{'training wall time (s)':32} {train_time:>10.1f}")
    print(f"{'env steps/s (incl. updates)':32} {args.lunar / train_time:>10.0f}")
    print(f"{f'mean eval return ({args.eval_episodes} greedy)':32} {np.mean(evaluation):>10.1f}")
    print(f"{'std eval return':32} {np.std(evaluation):>10.1f}")
    print(f"{'evaluation wall time (s)':32} {eval_time:>10.1f}")


def main(argv: list[str] | None = None) -> None:
    """Parse the command line and run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=3000, help="timed updates per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per implementation (median)")
    parser.add_argument(
        "--threads", type=int, nargs="+", default=[1, 2], help="torch thread counts to measure"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of data, networks and env")
    parser.add_argument(
        "--lunar", type=int, default=0, metavar="STEPS", help="also train on LunarLander-v3"
    )
    parser.add_argument("--eps-start", type=float, default=0.5, help="initial epsilon (thesis)")
    parser.add_argument("--eps-end", type=float, default=0.0, help="final epsilon (thesis)")
    parser.add_argument(
        "--eps-fraction", type=float, default=1.0, help="fraction of the steps epsilon decays over"
    )
    parser.add_argument("--eval-episodes", type=int, default=10, help="greedy evaluation episodes")
    parser.add_argument("--skip-throughput", action="store_true", help="only the Lunar Lander run")
    args = parser.parse_args(argv)
    if not args.skip_throughput:
        throughput(args)
    if args.lunar:
        lunar(args)


if __name__ == "__main__":
    main()
