"""``coachable envs``: the environments and their study metadata; ``--describe`` any env."""

from __future__ import annotations

import argparse
import json
from typing import Any

from envs import ENVS, StudyInfo, study_info


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable envs``."""
    parser.add_argument("--json", action="store_true", help="print the full metadata as JSON")
    parser.add_argument("--lang", default="en", choices=("en", "de"), help="label language")
    parser.add_argument(
        "--describe",
        metavar="ENV",
        help="describe one env: a name, a gymnasium id ('minigrid:MiniGrid-DoorKey-5x5-v0') or "
        "an experiment file (.toml): its actions, observation and the features chosen",
    )
    parser.add_argument(
        "--env-kwargs", metavar="JSON", help="gymnasium.make keywords for --describe, as JSON"
    )
    parser.add_argument(
        "--env-study", metavar="JSON", help="the env_study table for --describe, as JSON"
    )


def run(args: argparse.Namespace) -> int:
    """Print one block per environment (or JSON), or the description of one."""
    if args.describe:
        return describe(args)
    infos = [study_info(name) for name in ENVS]
    if args.json:
        print(json.dumps([i.to_json() for i in infos], indent=2, ensure_ascii=False))
        return 0
    for info in infos:
        print_study(info, args.lang)
        print()
    return 0


def print_study(info: StudyInfo, lang: str) -> None:
    """The study metadata as ``coachable envs`` lists it."""
    limit = info.interaction_limit if info.interaction_limit is not None else "none"
    variants = ", ".join(f"{v} ms" for v in info.step_wait_variants_ms)
    print(f"{info.name}  ({info.env_id})  {info.title.get(lang, info.title['en'])}")
    pace = f"{info.step_wait_ms} ms" + (f" (variants: {variants})" if variants else "")
    print(f"  step wait     {pace}")
    print(f"  max steps     {info.max_steps}")
    success = "yes" if info.has_success else "no"
    if info.success:
        success = f"when {info.success}"
    print(
        f"  interactions  limit {limit}; veto {'yes' if info.veto else 'no'}; "
        f"success reported {success}"
    )
    print("  actions")
    for i, a in enumerate(info.actions):
        keys = " ".join(a.keys) or "-"
        noop = "  (no-op)" if a.noop else ""
        label = a.label.get(lang, a.label["en"])
        print(f"    {i}  {a.glyph}  {a.name:<13} {label:<22} keys: {keys}{noop}")
        if info.action_values is not None:
            values = ", ".join(f"{v:g}" for v in info.action_values[i])
            print(f"                            executes [{values}]")


def describe(args: argparse.Namespace) -> int:
    """Print what Coachable makes of one env: study metadata, spaces, features and why."""
    from envs import EnvError, resolve_env

    try:
        spec = _reference(args)
    except (EnvError, ValueError) as err:
        print(f"error: {err}")
        return 2
    spec = resolve_env(spec)
    print_study(spec.study, args.lang)
    env = spec.make(render_mode=None)
    try:
        inner = getattr(env.unwrapped, "inner", None)
        print("  spaces")
        if inner is not None:
            print(f"    observation  {_space(inner.observation_space)}")
            print(f"    actions      {_space(inner.action_space)}")
        print(f"    learners see {_space(env.observation_space)}, {_space(env.action_space)}")
    finally:
        env.close()
    print("  features")
    for line in feature_lines(spec):
        print(f"    {line}")
    return 0


def _reference(args: argparse.Namespace) -> Any:
    from envs import resolve_env

    if args.describe.endswith(".toml"):
        from simulation.experiment import load_experiment

        return load_experiment(args.describe).env_spec
    kwargs = json.loads(args.env_kwargs) if args.env_kwargs else None
    study = json.loads(args.env_study) if args.env_study else None
    return resolve_env(args.describe, kwargs, study)


def feature_lines(spec: Any) -> list[str]:
    """Which features each kind of learner gets on ``spec``, why, and the configuration."""
    from agents.defaults import env_defaults

    base = env_defaults(spec)
    if "deep" not in base:
        lines = ["the thesis's settings (agents/defaults.py):"]
        for channel, cfg in base["channels"].items():
            lines.append(f"  {channel} ({cfg['kind']}): {_short(cfg['features'])}")
        return lines
    why = base["why"]
    linear = base["linear"]
    return [
        f"linear learners (sarsa, tamer, advice, srl): {why['linear']}",
        f"  {_short(linear) if linear is not None else 'none'}",
        f"deep learners (dqn, deep_tamer, deep_advice): {why['deep']}",
        f"  {_short(base['deep'])}",
        "override with env_study.features / env_study.deep_features, or per algorithm "
        "(q/f/a = { features = {...} })",
    ]


def _short(cfg: Any) -> str:
    """``cfg`` as JSON, long lists cut to their first values and their length."""

    def cut(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: cut(v) for k, v in value.items()}
        if isinstance(value, list) and len(value) > 6:
            return [*(round(v, 4) if isinstance(v, float) else v for v in value[:4]), "..."] + [
                f"{len(value)} values"
            ]
        if isinstance(value, list):
            return [round(v, 4) if isinstance(v, float) else v for v in value]
        return value

    return json.dumps(cut(cfg), ensure_ascii=False)


def _space(space: Any) -> str:
    """A space in one short line: a Box by shape, dtype and range, a Dict by its parts."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        low, high = space.low.reshape(-1), space.high.reshape(-1)
        if low.size <= 6:
            ranges = ", ".join(f"[{lo:g}, {hi:g}]" for lo, hi in zip(low, high, strict=True))
        else:
            ranges = f"values in [{low.min():g}, {high.max():g}]"
        return f"Box{space.shape} {space.dtype}: {ranges}"
    if isinstance(space, spaces.Dict):
        return "Dict(" + ", ".join(f"{k}: {_space(v)}" for k, v in space.spaces.items()) + ")"
    text = str(space)
    return text if len(text) < 80 else f"{type(space).__name__}(...)"
