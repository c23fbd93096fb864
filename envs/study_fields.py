"""The ``env_study`` table: every study field a researcher may set, the env's own defaults, checks.

Defaults come from the env where it knows them: ALE's ``get_action_meanings()``, MiniGrid's
``Actions``, highway-env's action names, a discretised ``Box``'s values, and for any other
``Discrete`` space "Action 1..n" with the keys 1..9 and 0. ``build_study`` applies the table on
top and refuses what the env cannot take (a key used twice, more labels than actions), naming
the field.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from gymnasium import spaces

from envs.discretise import DEFAULT_BINS, ActionGrid, action_grid
from envs.known import known_actions, known_defaults
from envs.observation import observation_adapter
from envs.study import ActionInfo, StudyInfo
from envs.success import success_rule
from envs.typos import did_you_mean

if TYPE_CHECKING:
    from envs.spec import EnvSpec

FIELDS: dict[str, str] = {
    "title": 'Display name: a text, or {en = "...", de = "..."}.',
    "names": 'Identifier per action in the data and protocol, e.g. ["left", "right"].',
    "labels": "Button label per action and language: {en = [...], de = [...]}.",
    "glyphs": 'A short text per action for its button, e.g. ["←", "→"].',
    "icons": 'An icon per action: "arrow-left", "arrow-right", "arrow-up", "arrow-down", "dot".',
    "keys": 'KeyboardEvent.key values per action: ["ArrowLeft", ["ArrowRight", "d"]].',
    "noop": 'The actions that do nothing, by name or index: ["none"] or [1].',
    "step_wait_ms": "Milliseconds between two executed actions in a live study.",
    "step_wait_variants_ms": "Other paces a condition may choose, in milliseconds.",
    "max_steps": "Steps after which an episode is truncated.",
    "interaction_limit": "Interactions a participant may give per episode (default: unlimited).",
    "success": 'When an episode succeeded: "terminated", "reward>0", "return>=200", "info.KEY".',
    "veto": "Whether a participant may veto the planned step.",
    "feedback_keys": 'Keys of good and bad feedback: {good = ["ArrowUp"], bad = ["ArrowDown"]}.',
    "discretize": "Values per dimension of a continuous (Box) action space (default 3).",
    "discretize_mode": '"product" (every combination) or "single" (one dimension at a time).',
    "dimensions": 'A name per action dimension for the labels, e.g. ["throttle"].',
    "features": "Feature configuration of the linear learners (agents/features.py).",
    "deep_features": "Feature configuration of the deep learners.",
    "observation_low": "Lower ends of the observation's ranges (for unbounded dimensions).",
    "observation_high": "Upper ends of the observation's ranges.",
}
"""Every key of ``env_study`` and what it means (docs/environments.md has the long form)."""

DIGIT_KEYS = ("1", "2", "3", "4", "5", "6", "7", "8", "9", "0")
DEFAULT_STEP_WAIT_MS = 100
DEFAULT_MAX_STEPS = 1000


def _fail(key: str, message: str) -> ValueError:
    from envs.spec import EnvError

    return EnvError(f"env_study.{key}: {message}")


def _check_keys(table: dict[str, Any]) -> None:
    for key in table:
        if key not in FIELDS:
            hint = did_you_mean(key, FIELDS)
            raise _fail(key, f"unknown field{hint}; expected one of {', '.join(FIELDS)}")


def build_study(spec: EnvSpec) -> StudyInfo:
    """The study metadata of ``spec``: the env's defaults, then its ``env_study`` table."""
    from envs.spec import EnvError

    try:
        return _build_study(spec)
    except EnvError:
        raise
    except ValueError as err:  # the discretisation's and the success rule's own checks
        raise EnvError(str(err)) from None


def _build_study(spec: EnvSpec) -> StudyInfo:
    table = spec.study_fields
    _check_keys(table)
    if spec.builtin:
        from envs import env_class

        if "discretize" in table or "discretize_mode" in table:
            raise _fail(
                "discretize",
                f"{spec.env}'s actions are already discrete (Discrete); remove discretize",
            )
        base = env_class(spec.env).study
        return _apply(base, table, len(base.actions))
    from envs.spec import gym_make

    env = gym_make(spec.env, spec.kwargs, render_mode=None)
    try:
        base = _generic_study(spec, env)
    finally:
        env.close()
    return _apply(base, table, len(base.actions))


def _generic_study(spec: EnvSpec, env: Any) -> StudyInfo:
    table = spec.study_fields
    space = env.action_space
    observation_adapter(env.observation_space)  # refuses observations without numbers now
    known = known_defaults(env.unwrapped)
    grid: ActionGrid | None = None
    if "discretize" in table or "discretize_mode" in table or isinstance(space, spaces.Box):
        grid = action_grid(
            space,
            table.get("discretize", DEFAULT_BINS),
            table.get("discretize_mode", "product"),
            table.get("dimensions", known.get("dimensions")),
        )
        actions = _grid_actions(grid)
    elif isinstance(space, spaces.Discrete):
        actions = known_actions(env.unwrapped) or _numbered_actions(int(space.n))
        if len(actions) != int(space.n):
            actions = _numbered_actions(int(space.n))
    else:
        from envs.spec import EnvError

        raise EnvError(
            f"env: {spec.env}'s action space {space} is neither Discrete nor Box; Coachable "
            "takes discrete actions and continuous ones it discretises (env_study.discretize)"
        )
    fps = (env.metadata or {}).get("render_fps")
    step_wait = known.get("step_wait_ms") or (
        max(50, round(1000 / fps)) if fps else DEFAULT_STEP_WAIT_MS
    )
    limit = getattr(env.spec, "max_episode_steps", None) if env.spec else None
    max_steps = limit or getattr(env.unwrapped, "max_steps", None) or DEFAULT_MAX_STEPS
    title = spec.env.split(":", 1)[-1]
    return StudyInfo(
        name=spec.env,
        env_id=spec.env,
        title={"en": title, "de": title},
        actions=actions,
        step_wait_ms=int(step_wait),
        max_steps=int(max_steps),
        has_success=known.get("success") is not None,
        success=known.get("success"),
        action_values=grid.values if grid is not None else None,
        observation_low=known.get("observation_low"),
        observation_high=known.get("observation_high"),
    )


def _numbered_actions(n: int) -> tuple[ActionInfo, ...]:
    return tuple(
        ActionInfo(
            f"action_{i + 1}",
            {"en": f"Action {i + 1}", "de": f"Aktion {i + 1}"},
            str(i + 1),
            "dot",
            (DIGIT_KEYS[i],) if i < len(DIGIT_KEYS) else (),
        )
        for i in range(n)
    )


def _grid_actions(grid: ActionGrid) -> tuple[ActionInfo, ...]:
    actions = []
    one_dim = len(grid.dimensions) == 1
    for i, point in enumerate(grid.values):
        if one_dim:
            v = point[0]
            icon = "dot" if v == 0 else ("arrow-left" if v < 0 else "arrow-right")
            glyph = grid.label(i).split(" ", 1)[1]
        else:
            icon, glyph = "dot", str(i + 1)
        actions.append(
            ActionInfo(
                grid.name(i),
                {"en": grid.label(i, "en"), "de": grid.label(i, "de")},
                glyph,
                icon,
                (DIGIT_KEYS[i],) if i < len(DIGIT_KEYS) else (),
                noop=all(v == 0 for v in point),
            )
        )
    return tuple(actions)


def _per_action(values: Any, key: str, n: int, item: type) -> list[Any] | None:
    if values is None:
        return None
    if not isinstance(values, list) or not all(isinstance(v, item) for v in values):
        raise _fail(key, f"expected a list with one {item.__name__} per action, got {values!r}")
    if len(values) > n:
        raise _fail(key, f"{len(values)} entries for {n} actions; give at most one per action")
    return values


def _apply(base: StudyInfo, table: dict[str, Any], n: int) -> StudyInfo:
    actions = [dataclasses.asdict(a) for a in base.actions]
    for a in actions:
        a["label"] = dict(a["label"])
    names = _per_action(table.get("names"), "names", n, str)
    for i, name in enumerate(names or []):
        actions[i]["name"] = name
    labels = table.get("labels")
    if labels is not None:
        if not isinstance(labels, dict) or not set(labels) <= {"en", "de"}:
            raise _fail("labels", f"expected {{en = [...], de = [...]}}, got {labels!r}")
        for lang, texts in labels.items():
            for i, text in enumerate(_per_action(texts, f"labels.{lang}", n, str) or []):
                actions[i]["label"][lang] = text
    for key, field in (("glyphs", "glyph"), ("icons", "icon")):
        for i, value in enumerate(_per_action(table.get(key), key, n, str) or []):
            actions[i][field] = value
    keys = table.get("keys")
    if keys is not None:
        if not isinstance(keys, list) or len(keys) > n:
            raise _fail("keys", f"expected a list of at most {n} entries (one per action)")
        for i, k in enumerate(keys):
            pressed = [k] if isinstance(k, str) else k
            if not isinstance(pressed, list) or not all(isinstance(p, str) for p in pressed):
                raise _fail(f"keys[{i}]", f"expected a key or a list of keys, got {k!r}")
            actions[i]["keys"] = tuple(pressed)
    if "noop" in table:
        noop = table["noop"]
        if not isinstance(noop, list):
            raise _fail("noop", f"expected a list of action names or indices, got {noop!r}")
        chosen = {_action_of(actions, v) for v in noop}
        for i, a in enumerate(actions):
            a["noop"] = i in chosen
    _check_unique(actions)
    infos = tuple(ActionInfo(**{**a, "keys": tuple(a["keys"])}) for a in actions)
    changes: dict[str, Any] = {"actions": infos}
    changes.update(_scalars(table))
    if "success" in changes:
        changes["has_success"] = changes["success"] is not None
    study = dataclasses.replace(base, **changes)
    _check_feedback_keys(study)
    return study


def _action_of(actions: list[dict[str, Any]], value: Any) -> int:
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(actions):
        return value
    for i, a in enumerate(actions):
        if a["name"] == value:
            return i
    valid = ", ".join(f"{i} ({a['name']})" for i, a in enumerate(actions))
    raise _fail("noop", f"no action {value!r}; the actions are {valid}")


def _check_unique(actions: list[dict[str, Any]]) -> None:
    seen: dict[str, int] = {}
    for i, a in enumerate(actions):
        if a["name"] in [b["name"] for b in actions[:i]]:
            raise _fail("names", f"name {a['name']!r} is used twice; give each action its own")
        for k in a["keys"]:
            if k in seen:
                j = seen[k]
                raise _fail(
                    "keys",
                    f"key {k!r} is used by action {j} ({actions[j]['name']}) and action {i} "
                    f"({a['name']}); give each action its own keys",
                )
            seen[k] = i


def _scalars(table: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if "title" in table:
        title = table["title"]
        if isinstance(title, str):
            title = {"en": title, "de": title}
        if not isinstance(title, dict) or "en" not in title:
            raise _fail("title", f'expected a text or {{en = "...", de = "..."}}, got {title!r}')
        out["title"] = {"de": title["en"], **title}
    for key, least in (("step_wait_ms", 1), ("max_steps", 1), ("interaction_limit", 0)):
        if key in table:
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise _fail(key, f"expected an integer >= {least}, got {value!r}")
            out[key] = value
    if "step_wait_variants_ms" in table:
        variants = table["step_wait_variants_ms"]
        if not isinstance(variants, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in variants
        ):
            raise _fail("step_wait_variants_ms", f"expected a list of integers >= 1: {variants!r}")
        out["step_wait_variants_ms"] = tuple(variants)
    if "success" in table:
        rule = table["success"]
        out["success"] = None if rule in ("", "none") else success_rule(rule).text
    if "veto" in table:
        if not isinstance(table["veto"], bool):
            raise _fail("veto", f"expected true or false, got {table['veto']!r}")
        out["veto"] = table["veto"]
    if "feedback_keys" in table:
        fk = table["feedback_keys"]
        if not isinstance(fk, dict) or set(fk) != {"good", "bad"}:
            raise _fail("feedback_keys", f"expected {{good = [...], bad = [...]}}, got {fk!r}")
        out["feedback_keys"] = {k: tuple([v] if isinstance(v, str) else v) for k, v in fk.items()}
    for key in ("features", "deep_features"):
        if key in table:
            if not isinstance(table[key], dict) or "kind" not in table[key]:
                raise _fail(key, f'expected a table with a "kind", got {table[key]!r}')
            out[key] = dict(table[key])
    for key in ("observation_low", "observation_high"):
        if key in table:
            values = table[key]
            if not isinstance(values, list) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in values
            ):
                raise _fail(key, f"expected a list of numbers, one per dimension, got {values!r}")
            out[key] = tuple(float(v) for v in values)
    return out


def _check_feedback_keys(study: StudyInfo) -> None:
    good, bad = study.feedback_keys["good"], study.feedback_keys["bad"]
    both = set(good) & set(bad)
    if both:
        raise _fail("feedback_keys", f"{sorted(both)} mean both good and bad; keep them apart")
