"""Oracles for envs the thesis had none for: a policy that knows the right action.

A policy oracle advises what a policy does in the state shown, and judges the planned action
+1 when it is that action, else -1, as the thesis's Mountain Car oracle does with its rule. The
policy is one of:

- ``"module:callable"``: any importable callable from the observation to an action, e.g.
  ``envs.teachers.cartpole_policy:balance``;
- a saved Coachable agent (a ``.zip`` checkpoint of ``agents.checkpoint.save_agent``), whose
  greedy choice is advised;
- a stable-baselines3 model file (``.zip`` of ``model.save``; the algorithm is read from it,
  or named as ``"sb3:PPO:path.zip"``), whose deterministic ``predict`` is advised;
- the name of one of the thesis's envs, whose oracle then teaches another env.

When the policy's actions are not the env's own (a continuous policy, or the discrete Mountain
Car oracle teaching MountainCarContinuous), ``actions`` gives the continuous point each of its
actions stands for; a continuous answer is taken as a point directly. The advice is then the
env's action nearest to that point (``study.action_values``).
"""

from __future__ import annotations

import importlib
import io
import json
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

SB3_ALGORITHMS = ("DQN", "PPO", "A2C", "SAC", "TD3", "DDPG")
DEFAULT_PROBABILITY = 0.1
"""Chance per step that a policy oracle interacts, as the Lunar Lander oracle's."""


class PolicyOracle:
    """Advises a policy's action; feedback +1 for the planned action when it is that action."""

    def __init__(
        self,
        policy: Callable[[Any], Any],
        actions: Sequence[Sequence[float]] | None = None,
        default_probability: float = DEFAULT_PROBABILITY,
        source: str = "policy",
        field: str = "teacher.oracle",
    ) -> None:
        self.policy = policy
        self.actions = None if actions is None else np.asarray(actions, dtype=np.float64)
        self.default_probability = default_probability
        self.source = source
        self.field = field

    def advice(self, env: Any, state: Any) -> int:
        """The env's action the policy takes (or the one nearest to the point it names)."""
        answer = self.policy(state)
        values = getattr(env.unwrapped.study, "action_values", None) if env is not None else None
        if self.actions is not None:
            index = int(np.asarray(answer).reshape(-1)[0])
            if not 0 <= index < len(self.actions):
                raise ValueError(
                    f"{self.source} answered action {index}, but {self.field}_actions maps "
                    f"only {len(self.actions)} actions"
                )
            return _nearest(values, self.actions[index], self.source, self.field)
        answer = np.asarray(answer)
        if np.issubdtype(answer.dtype, np.integer) or answer.dtype == bool:
            return int(answer.reshape(-1)[0])
        return _nearest(values, answer.astype(np.float64).reshape(-1), self.source, self.field)

    def feedback(self, env: Any, state: Any, action: int) -> int:
        """+1 if ``action`` is the advised one, else -1."""
        return 1 if int(action) == self.advice(env, state) else -1


def _nearest(values: Any, point: np.ndarray, source: str, field: str) -> int:
    if values is None:
        raise ValueError(
            f"{field}: {source} names continuous actions, but the env's actions are discrete; "
            f"remove {field}_actions or discretise the env"
        )
    grid = np.asarray(values, dtype=np.float64)
    if grid.shape[1] != point.size:
        raise ValueError(
            f"{field}: {source} names {point.size}-dimensional actions; "
            f"the env's have {grid.shape[1]}"
        )
    return int(np.argmin(((grid - point) ** 2).sum(axis=1)))


def policy_oracle(
    source: str,
    actions: Sequence[Sequence[float]] | None = None,
    field: str = "teacher.oracle",
) -> PolicyOracle:
    """The oracle ``source`` names; ValueError names ``field`` and what it expected."""
    path = source.split(":", 2)[-1] if source.startswith("sb3:") else source
    if path.endswith(".zip") or Path(path).is_file():
        policy = _model_policy(source, field)
    elif ":" in source:
        policy = _callable(source, field)
    else:
        from envs.teachers import ORACLES, make_oracle

        if source not in ORACLES:
            raise ValueError(
                f"{field}: expected an env name ({', '.join(ORACLES)}), 'module:callable' or "
                f"a model file (.zip), got {source!r}"
            )
        oracle = make_oracle(source)
        return PolicyOracle(
            lambda obs: oracle.advice(None, obs),
            actions,
            oracle.default_probability,
            source,
            field,
        )
    return PolicyOracle(policy, actions, source=source, field=field)


def _callable(source: str, field: str) -> Callable[[Any], Any]:
    module_name, _, name = source.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        raise ValueError(f"{field}: cannot import {module_name!r} ({err})") from None
    target: Any = module
    for part in name.split("."):
        target = getattr(target, part, None)
        if target is None:
            raise ValueError(f"{field}: {module_name!r} has no {name!r}")
    if not callable(target):
        raise ValueError(f"{field}: {source!r} is not callable")
    return target


def _model_policy(source: str, field: str) -> Callable[[Any], Any]:
    algorithm = None
    path = source
    if source.startswith("sb3:"):
        _, algorithm, path = source.split(":", 2)
    file = Path(path)
    if not file.is_file():
        raise ValueError(f"{field}: no model file {path!r}")
    data = file.read_bytes()
    try:
        names = zipfile.ZipFile(io.BytesIO(data)).namelist()
    except zipfile.BadZipFile:
        raise ValueError(f"{field}: {path!r} is not a zip (a checkpoint or an SB3 model)") from None
    if "manifest.json" in names and algorithm is None:
        return _agent_policy(data)
    if "data" in names:
        return _sb3_policy(data, algorithm, path, field)
    raise ValueError(f"{field}: {path!r} is neither a Coachable checkpoint nor an SB3 model")


def _agent_policy(data: bytes) -> Callable[[Any], int]:
    from agents.checkpoint import load_agent

    agent = load_agent(data).frozen(model="fused", seed=0)
    return lambda obs: agent.begin_episode(obs)


def _sb3_policy(data: bytes, algorithm: str | None, path: str, field: str) -> Callable:
    import stable_baselines3

    if algorithm is None:
        algorithm = _sb3_algorithm(data)
    if algorithm not in SB3_ALGORITHMS:
        raise ValueError(
            f"{field}: cannot tell which algorithm saved {path!r}; name it as "
            f"'sb3:ALGORITHM:{path}' with ALGORITHM one of {', '.join(SB3_ALGORITHMS)}"
        )
    model = getattr(stable_baselines3, algorithm).load(io.BytesIO(data), device="cpu")
    return lambda obs: model.predict(obs, deterministic=True)[0]


def _sb3_algorithm(data: bytes) -> str | None:
    """The algorithm an SB3 zip was saved by, from its policy class's module."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        try:
            saved = json.loads(archive.read("data"))
        except (KeyError, ValueError):
            return None
    module = str(saved.get("policy_class", {}).get("__module__", ""))
    for name in SB3_ALGORITHMS:
        if f".{name.lower()}." in module + ".":
            return name
    return None
