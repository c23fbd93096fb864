"""``coachable envs``: the environments and their study metadata."""

from __future__ import annotations

import argparse
import json

from envs import ENVS, study_info


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable envs``."""
    parser.add_argument("--json", action="store_true", help="print the full metadata as JSON")
    parser.add_argument("--lang", default="en", choices=("en", "de"), help="label language")


def run(args: argparse.Namespace) -> int:
    """Print one block per environment (or JSON)."""
    infos = [study_info(name) for name in ENVS]
    if args.json:
        print(json.dumps([i.to_json() for i in infos], indent=2, ensure_ascii=False))
        return 0
    for info in infos:
        limit = info.interaction_limit if info.interaction_limit is not None else "none"
        variants = ", ".join(f"{v} ms" for v in info.step_wait_variants_ms)
        print(f"{info.name}  ({info.env_id})  {info.title[args.lang]}")
        pace = f"{info.step_wait_ms} ms" + (f" (variants: {variants})" if variants else "")
        print(f"  step wait     {pace}")
        print(f"  max steps     {info.max_steps}")
        print(
            f"  interactions  limit {limit}; veto {'yes' if info.veto else 'no'}; "
            f"success reported {'yes' if info.has_success else 'no'}"
        )
        print("  actions")
        for i, a in enumerate(info.actions):
            keys = " ".join(a.keys) or "-"
            noop = "  (no-op)" if a.noop else ""
            print(f"    {i}  {a.glyph}  {a.name:<13} {a.label[args.lang]:<22} keys: {keys}{noop}")
        print()
    return 0
