"""Format 0 checkpoints: the pickles of agents that Coachable stored before format 1, read safely.

Only :func:`agents.checkpoint.load_agent` calls this, and only for data that starts with a pickle
header. The unpickler allows the project's agent classes and the numpy and torch functions that
rebuild arrays, generators and tensors, nothing else; torch's own storage loader, which unpickles
without restriction, is replaced by one that reads tensors only. A pickle does not say which
environment the agent was built for: it is rebuilt through the registry for the environment whose
agent of that algorithm has the same features and models, and takes the old agent's state, so it
is saved as format 1 from then on.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import inspect
import io
import pickle
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from agents.agent import FusionAgent


def is_pickle(data: bytes) -> bool:
    """True for data that starts with the header of pickle protocol 2 to 5."""
    return len(data) >= 2 and data[0] == 0x80 and 2 <= data[1] <= 5


def _storage_from_bytes(data: bytes) -> Any:
    # torch.storage._load_from_bytes, the way a pickled tensor keeps its storage, loads with
    # weights_only=False: here the storage may hold tensors and nothing else.
    return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)


@functools.cache
def _format_0_globals() -> dict[tuple[str, str], Any]:
    """What a format 0 pickle may name: the agent's classes, numpy's and torch's rebuilders."""
    import numpy.random._pickle as numpy_random_pickle
    import numpy.random.bit_generator as bit_generator
    import torch._utils

    from agents import agent, credit, features, models, policy, replay, weights
    from agents.registry import LEARNERS, learner_classes

    try:
        from numpy import _core as numpy_core  # numpy 2
    except ImportError:  # pragma: no cover - numpy 1.26
        from numpy import core as numpy_core

    classes = [
        agent.FusionAgent,
        agent.Channel,
        credit.CreditWindow,
        features.OneHot,
        features.RBFGrid,
        features.TileCoding,
        features.Identity,
        features.Normalised,
        features.Select,
        features.Product,
        features.Concat,
        models.LinearModel,
        models.TableModel,
        policy.EpsilonGreedy,
        replay.ReplayMemory,
        weights.FixedWeights,
        weights.AdviceGate,
        weights.SimultaneousTraces,
        *(cls for channel in LEARNERS for cls in learner_classes(channel).values()),
    ]
    allowed: dict[tuple[str, str], Any] = {(c.__module__, c.__qualname__): c for c in classes}
    for core in ("numpy.core", "numpy._core"):
        allowed[(f"{core}.numeric", "_frombuffer")] = numpy_core.numeric._frombuffer
        allowed[(f"{core}.multiarray", "_reconstruct")] = numpy_core.multiarray._reconstruct
        allowed[(f"{core}.multiarray", "scalar")] = numpy_core.multiarray.scalar
    random = "numpy.random"
    allowed.update(
        {
            ("numpy", "dtype"): np.dtype,
            ("numpy", "ndarray"): np.ndarray,
            (f"{random}._pickle", "__generator_ctor"): numpy_random_pickle.__generator_ctor,
            (f"{random}._pickle", "__bit_generator_ctor"): (
                numpy_random_pickle.__bit_generator_ctor
            ),
            (f"{random}._pcg64", "PCG64"): np.random.PCG64,
            (f"{random}.bit_generator", "SeedSequence"): bit_generator.SeedSequence,
            (f"{random}.bit_generator", "__pyx_unpickle_SeedSequence"): getattr(
                bit_generator, "__pyx_unpickle_SeedSequence"
            ),
            ("collections", "OrderedDict"): __import__("collections").OrderedDict,
            ("collections", "deque"): __import__("collections").deque,
            ("torch._utils", "_rebuild_tensor_v2"): torch._utils._rebuild_tensor_v2,
            ("torch.storage", "_load_from_bytes"): _storage_from_bytes,
        }
    )
    return allowed


class _Format0Unpickler(pickle.Unpickler):
    """An unpickler that builds only what a format 0 checkpoint is made of."""

    def find_class(self, module: str, name: str) -> Any:
        found = _format_0_globals().get((module, name))
        if found is None:
            raise pickle.UnpicklingError(
                f"{module}.{name} is not part of an agent; a checkpoint may not name it"
            )
        return found


def load_format_0(data: bytes) -> FusionAgent:
    """The agent a format 0 checkpoint holds, rebuilt through the registry."""
    try:
        old = _Format0Unpickler(io.BytesIO(data)).load()
    except Exception as error:  # whatever a malformed pickle raises, the data is at fault
        raise ValueError(f"format 0 checkpoint refused: {error}") from None
    if not isinstance(old, FusionAgent):
        raise ValueError(f"format 0 checkpoint holds a {type(old).__name__}, not an agent")
    return _rebuilt(old)


def _rebuilt(old: FusionAgent) -> FusionAgent:
    """``old`` built again through the registry, for the environment it fits, with its state."""
    from agents.defaults import ENV_DEFAULTS
    from agents.registry import build_agent, resolve_config

    reasons = []
    for env in ENV_DEFAULTS:
        try:
            config = _settings_of(old, resolve_config(old.name, env))
            space = _observation_space(env)
            agent = build_agent(config, space, old.n_actions)
            _check_same_features(old, agent, space)
            agent.load_state_dict(old.state_dict())
        except (AttributeError, KeyError, TypeError, ValueError) as error:
            reasons.append(f"not {env}: {_why(error)}")
            continue
        return agent
    raise ValueError(
        f"format 0 checkpoint of {old.name!r}: no environment's agent is like it "
        f"({'; '.join(reasons)})"
    )


def _observation_space(env: str) -> spaces.Space:
    from envs import make_env

    instance = make_env(env)
    try:
        return instance.observation_space
    finally:
        instance.close()


def _settings_of(old: FusionAgent, config: dict[str, Any]) -> dict[str, Any]:
    """``config`` with the settings the objects of ``old`` were built with."""
    from agents.registry import learner_classes

    config = copy.deepcopy(config)
    for name, channel in old.channels.items():
        kinds = {cls: kind for kind, cls in learner_classes(name).items()}
        kind = kinds.get(type(channel.learner))
        if kind is None:
            raise ValueError(f"model {name!r} is a {type(channel.learner).__name__}")
        if name not in config:
            raise ValueError(f"{old.name} has no model {name!r}")
        if config[name]["kind"] != kind:
            config[name] = {"kind": kind, "features": config[name]["features"]}
        config[name].update(_learner_settings(channel.learner))
    rule = old.weight_rule
    config["weights"].update(
        {f.name: _plain(getattr(rule, f.name)) for f in dataclasses.fields(rule) if f.name != "xi"}
    )
    policy = old.policy
    config["policy"] = {
        "start": policy.start,
        "end": policy.end,
        "decay_episodes": policy.decay_episodes,
    }
    if old.credit is not None:
        c = old.credit
        config["credit"] = {
            "rule": c.rule,
            "k": c.k,
            "min_react": c.min_react,
            "max_react": c.max_react,
        }
    config["fusion"] = old.fusion
    return config


def _learner_settings(learner: Any) -> dict[str, Any]:
    """The keyword arguments ``learner`` was built with, read back from its attributes."""
    settings = {}
    for param in inspect.signature(type(learner)).parameters.values():
        if param.default is inspect.Parameter.empty or param.name in ("seed", "feature_sum"):
            continue
        if param.name == "memory_size":
            settings[param.name] = learner.memory.capacity
        elif hasattr(learner, param.name):
            settings[param.name] = _plain(getattr(learner, param.name))
    return settings


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, torch.device):
        return str(value)
    return value


def _check_same_features(old: FusionAgent, agent: FusionAgent, space: spaces.Space) -> None:
    if type(agent.weight_rule) is not type(old.weight_rule):
        raise ValueError(f"weight rule {type(old.weight_rule).__name__} differs")
    space.seed(0)
    states = [space.sample() for _ in range(3)]
    for name, channel in old.channels.items():
        features = agent.channels[name].features
        if features.n_features != channel.features.n_features:
            raise ValueError(
                f"model {name!r} has {channel.features.n_features} features, "
                f"this environment's {features.n_features}"
            )
        if not all(np.array_equal(channel.features(s), features(s)) for s in states):
            raise ValueError(f"the features of model {name!r} differ")


def _why(error: Exception) -> str:
    return f"missing {error}" if isinstance(error, KeyError) else str(error)
