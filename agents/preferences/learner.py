"""Q from the learned reward: any Q learner fed r̂ instead of, or added to, the env's reward.

``PreferenceQ`` sits in the Q channel of ``preference`` and ``sim_preference``. Its channel sees
the state through two feature maps side by side, the Q learner's and the reward model's
(``Concat``), so the reward model reads the very state every transition starts from, and the
agent, its checkpoints and its episode loop stay those of every other algorithm. Per transition
(s, a, r, s', a') the wrapped learner (SARSA(λ) or Double DQN, as the environment's defaults
say) is updated with

- ``reward = "replace"``: ``weight * z(s, a) + offset``;
- ``reward = "add"``: ``r + weight * z(s, a)``;

where z is r̂ standardised over the answered clips' steps (0 before the first answer). Double
DQN stores the reward when it stores the transition, so its memory keeps r̂ as it was then.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from agents.features import Concat, features_from_config
from agents.preferences.reward_model import RewardEnsemble
from agents.preferences.settings import PreferenceSettings


class PreferenceQ:
    """A Q learner whose reward is r̂ (or the env's reward plus r̂), as the settings say."""

    def __init__(
        self,
        inner: Any,
        model: RewardEnsemble,
        n_q: int,
        settings: PreferenceSettings,
        reward_features: Any,
    ) -> None:
        self.inner = inner
        self.model = model
        """The reward ensemble; the query source adds answers to it and trains it."""
        self.n_q = int(n_q)
        self.settings = settings
        self.reward_features = reward_features
        """The reward model's feature map of a state (clips are made with it)."""
        self.n_actions = inner.n_actions

    def values(self, phi: np.ndarray) -> np.ndarray:
        """Q of every action (the Q learner's part of the features)."""
        return self.inner.values(phi[: self.n_q])

    def begin_episode(self) -> None:
        """The Q learner's episode state (its traces) is cleared."""
        self.inner.begin_episode()

    def learned_reward(self, phi_reward: np.ndarray, action: int, reward: float) -> float:
        """The reward Q learns from for a step with reward features ``phi_reward``."""
        z = self.model.normalised(phi_reward, action)
        if self.settings.reward == "add":
            return float(reward) + self.settings.weight * z
        return self.settings.weight * z + self.settings.offset

    def update(
        self,
        phi: np.ndarray,
        action: int,
        reward: float,
        phi_next: np.ndarray,
        action_next: int | None,
        terminal: bool,
    ) -> None:
        """One update of the Q learner with the learned reward in place of ``reward``."""
        learned = self.learned_reward(phi[self.n_q :], action, reward)
        n = self.n_q
        self.inner.update(phi[:n], action, learned, phi_next[:n], action_next, terminal)

    def state_dict(self) -> dict[str, Any]:
        """The Q learner's state and the reward ensemble's (with its answers)."""
        return {"inner": self.inner.state_dict(), "model": self.model.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore both parts from :meth:`state_dict` of a learner with the same settings."""
        self.inner.load_state_dict(state["inner"])
        self.model.load_state_dict(state["model"])


def preference_channel(
    channel: Any, cfg: dict[str, Any], observation_space: spaces.Space, n_actions: int, seed: int
) -> Any:
    """The Q channel ``channel`` turned into a channel that learns from r̂ (see the module)."""
    from agents.agent import Channel

    settings = PreferenceSettings.from_config(cfg)
    reward_features = features_from_config(settings.features or {}, observation_space)
    model = RewardEnsemble(
        reward_features.n_features, n_actions, seed=seed, **settings.model_settings()
    )
    learner = PreferenceQ(
        channel.learner, model, channel.features.n_features, settings, reward_features
    )
    return Channel(Concat(channel.features, reward_features), learner)


def preference_learner(agent: Any) -> PreferenceQ | None:
    """The ``PreferenceQ`` of ``agent``, or None for an algorithm that asks no preferences."""
    channel = getattr(agent, "channels", {}).get("q")
    learner = getattr(channel, "learner", None)
    return learner if isinstance(learner, PreferenceQ) else None
