"""``coachable demo ENV``: watch an oracle teach an agent, as an animation a person can look at."""

from __future__ import annotations

import argparse
from pathlib import Path

from PIL import Image

from agents.episode import Episode, run_episode
from agents.registry import ALGORITHMS, make_agent
from coachable.plurals import counted
from envs import ENVS, make_env, study_info
from envs.frames import frame_with_overlay
from envs.teachers import make_oracle
from envs.teachers.oracle_teacher import make_teacher

DEFAULT_ALGORITHM = {"lunar_lander": "deep_advice"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable demo``."""
    parser.add_argument("env", choices=sorted(ENVS), help="the environment")
    parser.add_argument(
        "--algorithm",
        choices=sorted(ALGORITHMS),
        default=None,
        help="the algorithm (default: advice; deep_advice on lunar_lander)",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=3,
        help="training episodes before the recorded one (default: 3)",
    )
    parser.add_argument(
        "--human",
        action="store_true",
        help="teach with the human-like teacher model instead of the plain oracle",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of agent, env and teacher")
    parser.add_argument(
        "--out", type=Path, default=Path("demo"), help="output folder (default: ./demo)"
    )
    parser.add_argument(
        "--format",
        choices=("gif", "png"),
        default="gif",
        help="animated GIF or animated PNG (default: gif)",
    )
    parser.add_argument(
        "--max-frames",
        type=int,
        default=400,
        help="frames kept in the animation at most (default: 400)",
    )


def teacher_kinds(algorithm: str) -> tuple[str, ...]:
    """The interaction kinds an oracle gives when teaching ``algorithm``."""
    return ALGORITHMS[algorithm].kinds


def run(args: argparse.Namespace) -> int:
    """Train, record the last episode, write the animation; prints one line per episode."""
    algorithm = args.algorithm or DEFAULT_ALGORITHM.get(args.env, "advice")
    info = study_info(args.env)
    env = make_env(args.env)
    kinds = teacher_kinds(algorithm)
    teacher = make_teacher(
        make_oracle(args.env), kinds, human={} if args.human else None, seed=args.seed
    )
    teacher.begin_run(args.seed)
    agent = make_agent(algorithm, env, seed=args.seed, episodes=args.episodes + 1)
    step_wait = info.step_wait_ms / 1000.0
    frames: list[Image.Image] = []

    def record(episode: Episode) -> None:
        if len(frames) < args.max_frames:
            frames.append(Image.fromarray(frame_with_overlay(env, episode.agent.planned)))

    t = 0.0
    print(
        f"{algorithm} on {args.env}, taught by the {'human-like' if args.human else 'oracle'} "
        f"teacher ({', '.join(kinds) or 'no interaction'})"
    )
    for i in range(args.episodes + 1):
        teacher.begin_episode(i)
        episode = Episode(env, agent, kinds=kinds, interaction_limit=info.interaction_limit)
        last = i == args.episodes
        t = run_episode(
            episode, teacher, step_wait, t0=t, seed=args.seed + i, watch=record if last else None
        )
        counts = ", ".join(f"{k} {v}" for k, v in episode.counts.items() if v)
        success = "" if episode.success is None else f"  success {episode.success}"
        print(
            f"  episode {i + 1}: return {episode.ret:8.1f}  steps {len(episode.steps):4d}"
            f"  {counts}{success}"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"{args.env}-{algorithm}.{args.format}"
    duration = max(20, info.step_wait_ms // 2)
    frames[0].save(
        path,
        save_all=True,
        append_images=frames[1:],
        duration=duration,
        loop=0,
        **({"optimize": False} if args.format == "gif" else {}),
    )
    print(f"wrote {path} ({counted(len(frames), 'frames')})")
    return 0
