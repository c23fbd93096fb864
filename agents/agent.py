"""The fusion agent: the thesis's figure 3.1 as one step-driven object.

Every named algorithm is a ``FusionAgent`` with a different configuration of channels (each a
``Features`` and a learner), a weight rule, a fusion and a policy. The agent never reads a clock
and never blocks: the caller passes the time (seconds on its own timeline) with every call.

A typical driver, as in :mod:`agents.episode`::

    action = agent.begin_episode(state)
    agent.shown(t)                       # the planned action is on screen from t
    agent.feedback(+1, t_press)          # any number of interactions, any time
    action = agent.advice(2, t_press)    # advice for the current state replans at once
    action = agent.step(reward, next_state, terminated, truncated, t)   # executed; next plan
    agent.end_episode()

``save()`` gives the complete learning state as bytes and ``FusionAgent.load`` rebuilds the agent
from them; the format is :mod:`agents.checkpoint`'s. ``state_dict()`` is the same state as plain
data, gathered from the parts' own ``state_dict()``s.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.base import Features, Learner
from agents.credit import CreditWindow
from agents.fusion import FUSIONS, argmax_random
from agents.policy import EpsilonGreedy

CHANNELS = ("q", "f", "a", "a_s")
"""q: reward; f: feedback; a: advice; a_s: advice given at this step (Supervised Advice)."""


@dataclass
class Channel:
    """One information channel: the features of the state and the learner of its model."""

    features: Features
    learner: Learner


@dataclass
class Credit:
    """What one feedback event was credited to: (step, weight) pairs."""

    steps: list[tuple[int, float]] = field(default_factory=list)


class FusionAgent:
    """An interactive RL agent: up to four models, weighted and fused into one action."""

    def __init__(
        self,
        name: str,
        n_actions: int,
        channels: dict[str, Channel],
        weight_rule: Any,
        fusion: str = "ab",
        policy: EpsilonGreedy | None = None,
        credit: CreditWindow | None = None,
        seed: int | None = None,
    ) -> None:
        unknown = set(channels) - set(CHANNELS)
        if unknown:
            raise ValueError(f"unknown channel(s) {sorted(unknown)}; expected some of {CHANNELS}")
        if fusion not in FUSIONS:
            raise ValueError(f"unknown fusion {fusion!r}; expected one of {sorted(FUSIONS)}")
        if "f" in channels and credit is None:
            raise ValueError("an agent that learns from feedback needs a credit window")
        self.name = name
        self.n_actions = n_actions
        self.channels = channels
        self.weight_rule = weight_rule
        self.fusion = fusion
        self.policy = policy or EpsilonGreedy()
        self.credit = credit
        self.rng = np.random.default_rng(seed)
        self.learning = True
        self.override_weights: dict[str, float] | None = None
        self.episodes = 0
        self.blueprint: Any = None
        """How the registry built this agent (``agents.registry.Blueprint``); a checkpoint
        rebuilds the agent from it. None for an agent assembled by hand, which cannot be saved."""
        self._reset_episode_state()

    # -- what the agent knows -------------------------------------------------------------

    @property
    def learns_from(self) -> tuple[str, ...]:
        """The interaction kinds this agent learns from: feedback, advice."""
        kinds = []
        if "f" in self.channels:
            kinds.append("feedback")
        if "a" in self.channels or "a_s" in self.channels:
            kinds.append("advice")
        return tuple(kinds)

    @property
    def uses_reward(self) -> bool:
        """True when a model is learned from the environment's reward."""
        return "q" in self.channels

    def _reset_episode_state(self) -> None:
        self.step_index = 0
        self.state: Any = None
        self.phis: dict[str, np.ndarray] = {}
        self.planned: int | None = None
        self.vetoed: set[int] = set()
        self.advised_now = False
        self.got_feedback = False
        self.got_advice = False
        self._pending: tuple[np.ndarray, int, float] | None = None
        self.last_weights: dict[str, float] = {}

    def _features(self, state: Any) -> dict[str, np.ndarray]:
        # Channels often share one feature map: compute each distinct map once.
        done: dict[int, np.ndarray] = {}
        phis = {}
        for name, ch in self.channels.items():
            key = id(ch.features)
            if key not in done:
                done[key] = ch.features(state)
            phis[name] = done[key]
        return phis

    def values(self, phis: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Every model's value of every action in the current state (or given features)."""
        phis = self.phis if phis is None else phis
        return {name: ch.learner.values(phis[name]) for name, ch in self.channels.items()}

    def weights(self) -> dict[str, float]:
        """The models' weights in the current state."""
        if self.override_weights is not None:
            return dict(self.override_weights)
        return self.weight_rule.weights(self.phis, self.advised_now)

    # -- planning ---------------------------------------------------------------------------

    def _plan(self) -> int:
        allowed = None
        if self.vetoed and len(self.vetoed) < self.n_actions:
            allowed = np.ones(self.n_actions, dtype=bool)
            allowed[list(self.vetoed)] = False
        action = None
        if self.learning and self.policy.start + self.policy.end > 0.0:
            action = self.policy.explore(
                self.rng, allowed if allowed is not None else np.ones(self.n_actions, bool)
            )
        if action is None:
            weights = self.weights()
            self.last_weights = weights
            values = {
                name: ch.learner.values(self.phis[name])
                for name, ch in self.channels.items()
                if weights.get(name, 0.0) != 0.0 or self.fusion == "cs"
            }
            if not values:
                action = argmax_random(np.zeros(self.n_actions), self.rng, allowed)
            else:
                action = FUSIONS[self.fusion](values, weights, self.rng, allowed)
        self.planned = action
        return action

    def begin_episode(self, state: Any) -> int:
        """Start an episode in ``state``; returns the planned first action."""
        self._reset_episode_state()
        for ch in self.channels.values():
            ch.learner.begin_episode()
        self.weight_rule.begin_episode()
        self.policy.begin_episode(self.episodes)
        if self.credit is not None:
            self.credit.reset()
        self.state = state
        self.phis = self._features(state)
        return self._plan()

    def shown(self, t: float) -> None:
        """The planned action went on screen at time ``t`` (the start of its credit interval)."""
        if self.credit is not None and self.planned is not None:
            phi = self.phis["f"] if "f" in self.phis else next(iter(self.phis.values()))
            self.credit.shown(self.step_index, phi, self.planned, t)

    # -- interaction --------------------------------------------------------------------------

    def feedback(self, value: float, t: float) -> Credit:
        """Learn from feedback given at time ``t``; returns the steps it was credited to."""
        if "f" not in self.channels or self.credit is None:
            return Credit()
        credited = self.credit.credit(t)
        self.got_feedback = True
        if credited and self.learning:
            self.channels["f"].learner.update(value, [(p, a, w) for _, p, a, w in credited])
        return Credit([(step, w) for step, _, _, w in credited])

    def advice(self, action: int, t: float, state: Any = None) -> int | None:
        """Learn from advice of ``action``, for the current state unless ``state`` is given.

        Advice for the current state is followed at once where the algorithm says so (SRL,
        Supervised Advice): the planned action is replanned and returned.
        """
        if not 0 <= action < self.n_actions:
            raise ValueError(f"advised action {action} is not in 0..{self.n_actions - 1}")
        current = state is None
        phis = self.phis if current else self._features(state)
        self.got_advice = True
        if self.learning:
            for name in ("a", "a_s"):
                if name in self.channels:
                    self.channels[name].learner.update(phis[name], action)
        if current:
            self.advised_now = True
            return self._plan()
        return self.planned

    def veto(self, t: float) -> int | None:
        """The teacher vetoed the planned step: replan without that action.

        With a feedback model, a veto also counts as bad feedback for exactly that step.
        """
        if self.planned is None:
            return None
        vetoed = self.planned
        self.vetoed.add(vetoed)
        if "f" in self.channels and self.learning:
            self.channels["f"].learner.update(-1.0, [(self.phis["f"], vetoed, 1.0)])
            self.got_feedback = True
        return self._plan()

    # -- the environment's step -----------------------------------------------------------

    def step(
        self, reward: float, next_state: Any, terminated: bool, truncated: bool, t: float
    ) -> int | None:
        """The planned action was executed: learn, move on, and plan the next action.

        Returns the next planned action, or None when the episode is over.
        """
        executed = self.planned
        if executed is None:
            raise RuntimeError("step() before begin_episode()")
        next_phis = self._features(next_state)
        if self.learning:
            self._learn_reward(executed, reward, next_phis, terminated, truncated)
            for name, ch in self.channels.items():
                idle = not self.got_feedback if name == "f" else not self.got_advice
                if name != "q" and idle:
                    ch.learner.idle()
                consume = getattr(ch.learner, "consume", None)
                if consume is not None:
                    consume()
        self.weight_rule.step(self.phis, self.got_feedback, self.got_advice)
        self.step_index += 1
        self.state = next_state
        self.phis = next_phis
        self.vetoed = set()
        self.advised_now = False
        self.got_feedback = False
        self.got_advice = False
        if terminated or truncated:
            self.planned = None
            return None
        return self._plan()

    def _learn_reward(
        self,
        executed: int,
        reward: float,
        next_phis: dict[str, np.ndarray],
        terminated: bool,
        truncated: bool,
    ) -> None:
        if "q" not in self.channels:
            return
        q = self.channels["q"].learner
        phi = self.phis["q"]
        # SARSA learns from the action actually executed next, which advice may still change
        # after planning: so a transition is learned one step late, when that action is known.
        if self._pending is not None:
            p_phi, p_action, p_reward = self._pending
            q.update(p_phi, p_action, p_reward, phi, executed, False)
            self._pending = None
        if terminated:
            q.update(phi, executed, reward, next_phis["q"], None, True)
        elif truncated:
            # Time ran out, the state is not terminal: bootstrap from the greedy next action.
            greedy = argmax_random(
                q.values(next_phis["q"]), self.rng, np.ones(self.n_actions, bool)
            )
            q.update(phi, executed, reward, next_phis["q"], greedy, False)
        else:
            self._pending = (phi, executed, reward)

    def end_episode(self) -> None:
        """The episode is over (ended, truncated, or reset by the participant)."""
        self.episodes += 1
        self.planned = None
        self._pending = None

    # -- learning state ----------------------------------------------------------------------

    def save(self) -> bytes:
        """The complete learning state as bytes: models, traces, optimisers, memories, RNG."""
        from agents.checkpoint import save_agent

        return save_agent(self)

    @staticmethod
    def load(data: bytes) -> FusionAgent:
        """Rebuild an agent saved with :meth:`save`; ValueError when ``data`` is no checkpoint."""
        from agents.checkpoint import load_agent

        return load_agent(data)

    def state_dict(self) -> dict[str, Any]:
        """The learning state as plain data: every part's, and the episode in progress."""
        pending = None
        if self._pending is not None:
            phi, action, reward = self._pending
            pending = {"phi": phi, "action": action, "reward": reward}
        return {
            "episodes": self.episodes,
            "learning": self.learning,
            "fusion": self.fusion,
            "override_weights": self.override_weights,
            "rng": self.rng.bit_generator.state,
            "channels": {name: ch.learner.state_dict() for name, ch in self.channels.items()},
            "weights": self.weight_rule.state_dict(),
            "policy": self.policy.state_dict(),
            "credit": None if self.credit is None else self.credit.state_dict(),
            "episode": {
                "step_index": self.step_index,
                "state": self.state,
                "phis": dict(self.phis),
                "planned": self.planned,
                "vetoed": sorted(self.vetoed),
                "advised_now": self.advised_now,
                "got_feedback": self.got_feedback,
                "got_advice": self.got_advice,
                "pending": pending,
                "last_weights": dict(self.last_weights),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`state_dict` of an agent with the same configuration."""
        if set(state["channels"]) != set(self.channels):
            raise ValueError(
                f"the state has models {sorted(state['channels'])}, "
                f"this agent {sorted(self.channels)}"
            )
        if state["fusion"] not in FUSIONS:
            raise ValueError(f"unknown fusion {state['fusion']!r}")
        if (state["credit"] is None) != (self.credit is None):
            raise ValueError("the state's credit window does not match the agent's")
        for name, ch in self.channels.items():
            try:
                ch.learner.load_state_dict(state["channels"][name])
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError(f"model {name!r}: {_reason(error)}") from None
        parts = [("weights", self.weight_rule), ("policy", self.policy)]
        if self.credit is not None:
            parts.append(("credit", self.credit))
        for name, part in parts:
            try:
                part.load_state_dict(state[name])
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError(f"{name}: {_reason(error)}") from None
        self.rng.bit_generator.state = state["rng"]
        self.episodes = int(state["episodes"])
        self.learning = bool(state["learning"])
        self.fusion = state["fusion"]
        override = state["override_weights"]
        self.override_weights = None if override is None else dict(override)
        episode = state["episode"]
        self.step_index = int(episode["step_index"])
        self.state = episode["state"]
        if set(episode["phis"]) - set(self.channels):
            raise ValueError(f"features of unknown models {sorted(episode['phis'])}")
        self.phis = dict(episode["phis"])
        self.planned = episode["planned"]
        self.vetoed = set(episode["vetoed"])
        self.advised_now = bool(episode["advised_now"])
        self.got_feedback = bool(episode["got_feedback"])
        self.got_advice = bool(episode["got_advice"])
        pending = episode["pending"]
        self._pending = (
            None if pending is None else (pending["phi"], pending["action"], pending["reward"])
        )
        self.last_weights = dict(episode["last_weights"])

    def frozen(self, model: str = "fused", seed: int | None = None) -> FusionAgent:
        """A greedy copy that neither learns nor explores, for evaluation.

        ``model="q"`` follows the reward model alone (as the thesis evaluates in 5.3.3);
        ``"fused"`` follows the fusion with the weights the rule gives without interaction.
        """
        if model not in ("fused", "q"):
            raise ValueError(f"model must be 'fused' or 'q', got {model!r}")
        if model == "q" and "q" not in self.channels:
            raise ValueError(f"{self.name} has no reward model to evaluate alone")
        twin = copy.deepcopy(self)
        twin.learning = False
        twin.rng = np.random.default_rng(seed)
        if model == "q":
            twin.override_weights = {"q": 1.0}
            twin.fusion = "ab"
        return twin


def _reason(error: Exception) -> str:
    """An error's message; a missing key is named as one."""
    return f"missing {error}" if isinstance(error, KeyError) else str(error)
