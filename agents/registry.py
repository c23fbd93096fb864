"""Every named algorithm of the thesis as a configuration of the shared parts.

An algorithm says which channels it has, which weight rule combines them and which fusions it
allows; an environment's defaults (``agents/defaults.py``) say which features and learners fill
the channels. ``make_agent("sim_tamer", env)`` joins the two, applies overrides and builds a
``FusionAgent``. Adding an algorithm is adding an entry to ``ALGORITHMS`` (see docs/agents.md).
"""

from __future__ import annotations

import copy
import importlib
import inspect
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from agents.agent import CHANNELS, Channel, FusionAgent
from agents.credit import CreditWindow
from agents.defaults import algorithm_defaults, channel_defaults, env_defaults
from agents.features import features_from_config
from agents.fusion import FUSION_C, FUSIONS
from agents.policy import EpsilonGreedy
from agents.weights import weight_rule_from_config

LEARNERS: dict[str, dict[str, str]] = {
    "q": {"sarsa": "agents.learners.sarsa:SarsaLambda", "dqn": "agents.learners.dqn:DoubleDQN"},
    "f": {
        "tamer": "agents.learners.tamer:Tamer",
        "deep_tamer": "agents.learners.deep_tamer:DeepTamer",
        "coach": "agents.learners.coach:Coach",
    },
    "a": {
        "advice": "agents.learners.advice:Advice",
        "deep_advice": "agents.learners.deep_advice:DeepAdvice",
        "srl_table": "agents.learners.advice:SRLTable",
    },
    "a_s": {
        "srl_table": "agents.learners.advice:SRLTable",
        "advice": "agents.learners.advice:Advice",
    },
}
"""The learner kinds each channel can hold, as ``module:Class``: a learner's module is imported
when one is built, so reading the registry (a study file's check, the server's event loop)
never imports torch."""


def learner_class(channel: str, kind: str) -> type:
    """The class of learner ``kind`` in ``channel`` (its module imported now)."""
    module, name = LEARNERS[channel][kind].split(":")
    return getattr(importlib.import_module(module), name)


def learner_classes(channel: str) -> dict[str, type]:
    """Every learner class ``channel`` can hold, by kind."""
    return {kind: learner_class(channel, kind) for kind in LEARNERS[channel]}


TRACES = {"kind": "traces", "lambda_sim": 0.9, "a": 0.7}
"""The thesis's trace settings for the Simultaneous algorithms (5.2.3); C, the weight of each
traced channel, comes with the fusion (``agents.fusion.FUSION_C``) unless a setting gives it."""


@dataclass(frozen=True)
class Algorithm:
    """A named algorithm: its channels, weight rule and fusions."""

    name: str
    title: str
    channels: tuple[str, ...]
    weights: dict[str, Any]
    summary: str
    fusions: tuple[str, ...] = ("ab",)
    """The fusions that apply; the first is the default."""
    learners: dict[str, str] = field(default_factory=dict)
    """Learner kinds the algorithm fixes, whatever the environment's defaults say."""
    thesis: str = ""
    preferences: str | None = None
    """How Q uses the reward learned from preference answers: "replace" or "add"; None: no r̂."""

    @property
    def uses_reward(self) -> bool:
        """True when the environment's reward is learned (a Q model)."""
        return "q" in self.channels

    @property
    def kinds(self) -> tuple[str, ...]:
        """The interaction kinds the algorithm learns from."""
        kinds = []
        if "f" in self.channels:
            kinds.append("feedback")
        if "a" in self.channels or "a_s" in self.channels:
            kinds.append("advice")
        return tuple(kinds)


def _algorithms(*entries: Algorithm) -> dict[str, Algorithm]:
    return {a.name: a for a in entries}


ALGORITHMS = _algorithms(
    Algorithm(
        "sarsa",
        "SARSA(λ)",
        ("q",),
        {"kind": "fixed", "q": 1.0},
        "Reinforcement learning baseline: linear SARSA(lambda) from the environment's reward.",
        learners={"q": "sarsa"},
        thesis="2.2.1",
    ),
    Algorithm(
        "dqn",
        "Double DQN",
        ("q",),
        {"kind": "fixed", "q": 1.0},
        "Deep reinforcement learning baseline: Double DQN from the environment's reward.",
        learners={"q": "dqn"},
        thesis="2.2.1, 3.2.1",
    ),
    Algorithm(
        "tamer",
        "TAMER",
        ("f",),
        {"kind": "fixed", "f": 1.0},
        "Learns only from feedback: w_F = 1.",
        learners={"f": "tamer"},
        thesis="3.1.1",
    ),
    Algorithm(
        "deep_tamer",
        "DeepTAMER",
        ("f",),
        {"kind": "fixed", "f": 1.0},
        "TAMER with a neural network and a replay memory of credited feedback.",
        learners={"f": "deep_tamer"},
        thesis="3.1.1, 3.2.2",
    ),
    Algorithm(
        "advice",
        "Advice",
        ("a",),
        {"kind": "fixed", "a": 1.0},
        "Learns only from advice: a model of advised actions, w_A = 1.",
        learners={"a": "advice"},
        thesis="3.1.2",
    ),
    Algorithm(
        "deep_advice",
        "DeepAdvice",
        ("a",),
        {"kind": "fixed", "a": 1.0},
        "Advice with a neural network and a replay memory of advised states.",
        learners={"a": "deep_advice"},
        thesis="3.1.2, 3.2.3",
    ),
    Algorithm(
        "srl",
        "Supervised RL",
        ("q", "a"),
        {"kind": "gate", "default": "q", "advised": "a"},
        "Advice is followed when given, else SARSA: w_A = 1 if advised, w_Q = 1 - w_A.",
        learners={"a": "srl_table"},
        thesis="3.1.3",
    ),
    Algorithm(
        "sim_tamer",
        "Simultaneous TAMER",
        ("q", "f"),
        {**TRACES, "channels": ["f"]},
        "Q and F, w_F from feedback traces that decay: w_Q = 1, w_F = C xi^T f / |f|.",
        fusions=("ab", "cs"),
        thesis="3.1.4",
    ),
    Algorithm(
        "sim_advice",
        "Simultaneous Advice",
        ("q", "a"),
        {**TRACES, "channels": ["a"]},
        "Q and A, w_A from advice traces that decay.",
        fusions=("ab", "cs"),
        thesis="3.1.5",
    ),
    Algorithm(
        "sim",
        "Simultaneous",
        ("q", "f", "a"),
        {**TRACES, "channels": ["f", "a"]},
        "Q, F and A with a trace per human channel (C_F, C_A).",
        fusions=("ab", "cs"),
        thesis="3.1.6",
    ),
    Algorithm(
        "advised_tamer",
        "Advised TAMER",
        ("f", "a"),
        {**TRACES, "channels": ["f", "a"], "decay": False, "use_q": False},
        "F and A without reward: traces never decay, w_F + w_A normalised to 1.",
        fusions=("ab", "cs"),
        thesis="3.1.7",
    ),
    Algorithm(
        "supervised_advice",
        "Supervised Advice",
        ("a", "a_s"),
        {"kind": "gate", "default": "a", "advised": "a_s"},
        "Advice given now is followed (A_S); otherwise the learned advice model A_A.",
        learners={"a_s": "srl_table"},
        thesis="3.1.8",
    ),
    Algorithm(
        "preference",
        "Preferences",
        ("q",),
        {"kind": "fixed", "q": 1.0},
        "Q from r̂ alone: a Bradley–Terry reward model of the teacher's clip comparisons.",
        thesis="6.2",
        preferences="replace",
    ),
    Algorithm(
        "sim_preference",
        "Sim Preferences",
        ("q",),
        {"kind": "fixed", "q": 1.0},
        "Q from the environment's reward plus r̂ learned from clip comparisons.",
        thesis="6.2",
        preferences="add",
    ),
    Algorithm(
        "preference_tamer",
        "Preference TAMER",
        ("q", "f"),
        {**TRACES, "channels": ["f"]},
        "Sim TAMER on the learned reward: Q from r̂, F from feedback, w_F from feedback traces.",
        fusions=("ab", "cs"),
        thesis="3.1.4, 6.2",
        preferences="replace",
    ),
    Algorithm(
        "coach",
        "COACH",
        ("f",),
        {"kind": "fixed", "f": 1.0},
        "A softmax actor; feedback is the advantage of the executed action (MacGlashan 2017).",
        learners={"f": "coach"},
        thesis="6.2",
    ),
)

TOP_KEYS = ("q", "f", "a", "a_s", "weights", "credit", "policy", "fusion", "preferences")


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``override``, recursing into nested dicts."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def get_algorithm(name: str) -> Algorithm:
    """The algorithm called ``name``; the error lists the known ones."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def resolve_config(
    algorithm: str, env: Any, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The complete, readable configuration of ``algorithm`` on ``env`` with ``overrides``.

    Layers, later wins: the environment's defaults, the algorithm's own defaults on that
    environment (the thesis's tables), the learner kinds the algorithm fixes, ``overrides``.
    ``env`` is a name, a gymnasium id or an ``envs.EnvSpec``; ``cfg["env"]`` is its name.
    """
    algo = get_algorithm(algorithm)
    overrides = dict(overrides or {})
    unknown = set(overrides) - set(TOP_KEYS)
    if unknown:
        raise ValueError(
            f"{algorithm}: unknown setting(s) {sorted(unknown)}; expected some of {list(TOP_KEYS)}"
        )
    base = env_defaults(env)
    cfg: dict[str, Any] = {
        "algorithm": algorithm,
        "env": env if isinstance(env, str) else env.env,
        "fusion": algo.fusions[0],
        "weights": copy.deepcopy(algo.weights),
        "credit": base["credit"],
        "policy": base["policy"],
    }
    for ch in algo.channels:
        cfg[ch] = copy.deepcopy(base["channels"][ch])
        fixed = algo.learners.get(ch)
        if fixed is not None and fixed != cfg[ch]["kind"]:
            # Another learner kind: its settings do not carry over, only the features do.
            cfg[ch] = channel_defaults(base, ch, fixed)
    if algo.preferences is not None:
        from agents.preferences.settings import preference_config

        cfg["preferences"] = preference_config(algo.preferences, base["channels"]["f"]["features"])
    elif "preferences" in overrides:
        raise ValueError(f"{algorithm} asks no preferences; only preference algorithms do")
    cfg = deep_merge(cfg, algorithm_defaults(env, algorithm))
    cfg = deep_merge(cfg, overrides)
    _fill_fusion_c(cfg)
    for ch in set(CHANNELS) - set(algo.channels):
        if ch in cfg:
            raise ValueError(f"{algorithm} has no {ch!r} model; its models: {algo.channels}")
    if cfg["fusion"] not in algo.fusions:
        raise ValueError(
            f"{algorithm} does not use fusion {cfg['fusion']!r}; it allows {algo.fusions}"
        )
    return cfg


def _fill_fusion_c(cfg: dict[str, Any]) -> None:
    """Give every traced channel without a C the one of the configuration's fusion."""
    weights = cfg["weights"]
    if weights.get("kind") != "traces" or cfg["fusion"] not in FUSION_C:
        return
    c = weights.setdefault("c", {})
    if isinstance(c, dict):
        for channel in weights.get("channels", ()):
            c.setdefault(channel, FUSION_C[cfg["fusion"]])


def _build_learner(channel: str, cfg: dict[str, Any], features: Any, n_actions: int, seed: int):
    cfg = dict(cfg)
    kind = cfg.pop("kind", None)
    kinds = LEARNERS[channel]
    if kind not in kinds:
        raise ValueError(f"{channel}: unknown learner kind {kind!r}; expected one of {list(kinds)}")
    cls = learner_class(channel, kind)
    params = inspect.signature(cls).parameters
    positional = [p for p in params.values() if p.default is inspect.Parameter.empty]
    keywords = {p.name for p in params.values() if p.default is not inspect.Parameter.empty}
    unknown = set(cfg) - keywords
    if unknown:
        raise ValueError(
            f"{channel} ({kind}): unknown setting(s) {sorted(unknown)}; "
            f"expected some of {sorted(keywords - {'seed'})}"
        )
    if "seed" in keywords:
        cfg.setdefault("seed", seed)
    if "feature_sum" in keywords and getattr(features, "constant_sum", None) is not None:
        cfg.setdefault("feature_sum", features.constant_sum)
    args = (features.n_features, n_actions)[-len(positional) :] if positional else ()
    return cls(*args, **cfg)


@dataclass(frozen=True)
class Blueprint:
    """What :func:`build_agent` was given: enough to build the same agent again."""

    config: dict[str, Any]
    """The configuration :func:`resolve_config` made."""
    observation_space: gym.Space
    n_actions: int
    seed: int = 0
    episodes: int | None = None


def build_agent(
    cfg: dict[str, Any],
    observation_space: gym.Space,
    n_actions: int,
    seed: int = 0,
    episodes: int | None = None,
) -> FusionAgent:
    """A ``FusionAgent`` from a configuration made by :func:`resolve_config`."""
    algo = get_algorithm(cfg["algorithm"])
    channels: dict[str, Channel] = {}
    feature_cache: dict[str, Any] = {}
    for i, ch in enumerate(algo.channels):
        ch_cfg = dict(cfg[ch])
        feat_cfg = ch_cfg.pop("features", {"kind": "identity"})
        key = repr(sorted(feat_cfg.items()))
        if key not in feature_cache:
            feature_cache[key] = features_from_config(feat_cfg, observation_space)
        features = feature_cache[key]
        learner = _build_learner(ch, ch_cfg, features, n_actions, seed * 1000 + i)
        channels[ch] = Channel(features, learner)
    if algo.preferences is not None:
        from agents.preferences.learner import preference_channel

        channels["q"] = preference_channel(
            channels["q"], cfg["preferences"], observation_space, n_actions, seed * 1000 + 7
        )
    policy_cfg = dict(cfg["policy"])
    unknown = set(policy_cfg) - {"start", "end", "decay_episodes"}
    if unknown:
        raise ValueError(
            f"policy: unknown setting(s) {sorted(unknown)}; expected start, end, decay_episodes"
        )
    if policy_cfg.get("decay_episodes") is None:
        policy_cfg["decay_episodes"] = episodes or 1
    credit = None
    if "f" in channels:
        credit_cfg = dict(cfg["credit"])
        allowed = {"rule", "k", "min_react", "max_react"}
        unknown = set(credit_cfg) - allowed
        if unknown:
            raise ValueError(
                f"credit: unknown setting(s) {sorted(unknown)}; expected some of {sorted(allowed)}"
            )
        credit = CreditWindow(**credit_cfg)
    if cfg["fusion"] not in FUSIONS:
        raise ValueError(f"unknown fusion {cfg['fusion']!r}; expected one of {sorted(FUSIONS)}")
    agent = FusionAgent(
        name=cfg["algorithm"],
        n_actions=n_actions,
        channels=channels,
        weight_rule=weight_rule_from_config(cfg["weights"]),
        fusion=cfg["fusion"],
        policy=EpsilonGreedy(**policy_cfg),
        credit=credit,
        seed=seed,
    )
    agent.blueprint = Blueprint(copy.deepcopy(cfg), observation_space, n_actions, seed, episodes)
    return agent


def make_agent(
    algorithm: str,
    env: gym.Env | str,
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
    episodes: int | None = None,
) -> FusionAgent:
    """Build the agent of ``algorithm`` for ``env`` (an env, its name, id or ``EnvSpec``)."""
    from envs import env_spec_of, make_env

    if isinstance(env, gym.Env):
        name, instance = env_spec_of(env), env
    else:
        name, instance = env, make_env(env)
    cfg = resolve_config(algorithm, name, overrides)
    n_actions = int(instance.action_space.n)
    return build_agent(cfg, instance.observation_space, n_actions, seed=seed, episodes=episodes)
