"""Q from the environment's reward with a neural network: Double DQN (thesis 2.2.1, 3.2.1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from agents.networks import NetworkLearner
from agents.replay import ReplayMemory

LOSSES = {"mse": functional.mse_loss, "huber": functional.huber_loss}


def double_dqn_targets(
    reward: torch.Tensor,
    done: torch.Tensor,
    q_next: torch.Tensor,
    q_next_target: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """t_i = r_i + gamma (1 - d_i) Q'(s'_i, argmax_a Q(s'_i, a)) (thesis 3.2.1).

    ``q_next`` and ``q_next_target`` are Q(s'_i, .) and Q'(s'_i, .), shape (N, n_actions); ``done``
    is 1 for a transition that ended the episode. The thesis writes gamma d_i with d_i meaning "not
    done": nothing is bootstrapped from a terminal state.
    """
    # Q chooses the next action and Q' values it: Double DQN's cure for the max's overestimation.
    best = q_next.argmax(dim=1, keepdim=True)
    return reward + gamma * (1.0 - done) * q_next_target.gather(1, best).squeeze(1)


class DoubleDQN(NetworkLearner):
    """Double DQN with a replay memory and a target network Q' copied from Q every few steps.

    Steps are environment steps, i.e. calls of :meth:`update`, as in the thesis ("the target
    network was updated every 25th step") and in stable-baselines3: the warm-up counts, and
    ``target_update`` means the same whatever ``train_every`` and ``gradient_steps`` are.

    Args:
        n_inputs: length of the feature vector (the raw state for Lunar Lander).
        n_actions: number of discrete actions, one network output each.
        lr: Adam step size (thesis 5.3.3: 1e-3).
        gamma: discount factor (thesis 5.3.3: 0.99).
        batch_size: transitions N per gradient step (thesis 5.3.3: 64).
        memory_size: transitions the replay memory holds before it overwrites the oldest.
        target_update: Q' = Q after every ``target_update``-th environment step (thesis 5.3.3:
            25), before that step's gradient steps.
        learning_starts: transitions in the memory before the first gradient step (default
            ``batch_size``, the least a batch can be drawn from).
        train_every: train after every ``train_every``-th environment step.
        gradient_steps: gradient steps each time it trains, each on a fresh batch
            (``train_every=4, gradient_steps=4`` is stable-baselines3's ``train_freq=4,
            gradient_steps=-1``).
        max_grad_norm: scale each gradient down to at most this norm (stable-baselines3: 10);
            None does not clip, as in the thesis.
        hidden: hidden layer sizes (thesis 5.3.3: 150 and 120).
        seed: seeds the initial parameters and the replay sampling.
        loss: ``"mse"`` as in the thesis, or ``"huber"`` (smooth L1, as in many DQN codes).
        device: torch device of the networks.
        activation: hidden layer activation.
        image_shape: (channels, height, width) when the features are frames: the network then
            starts with convolutions (``agents.networks.ConvNet``).
    """

    _networks = ("net", "target_net")
    _counters = ("n_transitions",)

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        lr: float = 1e-3,
        gamma: float = 0.99,
        batch_size: int = 64,
        memory_size: int = 50_000,
        target_update: int = 25,
        learning_starts: int | None = None,
        train_every: int = 1,
        gradient_steps: int = 1,
        max_grad_norm: float | None = None,
        hidden: Sequence[int] = (150, 120),
        seed: int = 0,
        loss: str = "mse",
        device: str | torch.device = "cpu",
        activation: str = "relu",
        image_shape: Sequence[int] | None = None,
    ) -> None:
        learning_starts = batch_size if learning_starts is None else learning_starts
        if learning_starts < batch_size:
            raise ValueError(f"learning_starts ({learning_starts}) < batch_size ({batch_size})")
        if batch_size > memory_size:
            raise ValueError(f"batch_size ({batch_size}) > memory_size ({memory_size})")
        if train_every < 1 or gradient_steps < 1 or target_update < 1:
            raise ValueError("train_every, gradient_steps and target_update must be at least 1")
        if max_grad_norm is not None and max_grad_norm <= 0:
            raise ValueError(f"max_grad_norm must be positive or None, got {max_grad_norm}")
        if loss not in LOSSES:
            raise ValueError(f"loss must be one of {sorted(LOSSES)}, got {loss!r}")
        memory = ReplayMemory(
            memory_size,
            {
                "phi": ((n_inputs,), np.float32),
                "action": ((), np.int64),
                "reward": ((), np.float32),
                "phi_next": ((n_inputs,), np.float32),
                "done": ((), np.float32),
            },
        )
        super().__init__(
            n_inputs, n_actions, memory, lr, hidden, activation, seed, device, image_shape
        )
        self.gamma = gamma
        self.batch_size = batch_size
        self.target_update = target_update
        self.learning_starts = learning_starts
        self.train_every = train_every
        self.gradient_steps = gradient_steps
        self.max_grad_norm = max_grad_norm
        self.loss = loss
        self.target_net = self._copy_of_net()
        self.n_transitions = 0

    def update(
        self,
        phi: np.ndarray,
        action: int,
        reward: float,
        phi_next: np.ndarray,
        action_next: int | None,
        terminal: bool,
    ) -> None:
        """Store the transition (one environment step); copy Q' and train when they are due.

        ``action_next`` is not used: Double DQN is off-policy. ``terminal`` must be True only when
        the episode ended in the environment (termination), not when it was cut off by a time limit.
        """
        self.memory.push(
            phi=phi, action=action, reward=reward, phi_next=phi_next, done=float(terminal)
        )
        self.n_transitions += 1
        if self.n_transitions % self.target_update == 0:
            self.copy_target()
        if len(self.memory) >= self.learning_starts and self.n_transitions % self.train_every == 0:
            for _ in range(self.gradient_steps):
                self.train_on(self.memory.sample(self.batch_size, self.rng))

    def copy_target(self) -> None:
        """Q' = Q: the target network takes the online network's parameters."""
        self.target_net.load_state_dict(self.net.state_dict())

    def td_targets(self, batch: dict[str, np.ndarray]) -> torch.Tensor:
        """The Double DQN targets t_i of a batch with fields reward, phi_next and done."""
        with torch.no_grad():
            phi_next = self.tensor(batch["phi_next"])
            return double_dqn_targets(
                self.tensor(batch["reward"]),
                self.tensor(batch["done"]),
                self.net(phi_next),
                self.target_net(phi_next),
                self.gamma,
            )

    def train_on(self, batch: dict[str, np.ndarray]) -> float:
        """One gradient step on the error between Q(s_i, a_i) and t_i (thesis 3.2.1); returns it.

        Q' is left alone: :meth:`update` copies it on its schedule of environment steps.
        """
        targets = self.td_targets(batch)
        actions = self.tensor(batch["action"], torch.int64).unsqueeze(1)
        q = self.net(self.tensor(batch["phi"])).gather(1, actions).squeeze(1)
        return self.step(LOSSES[self.loss](q, targets), self.max_grad_norm)

    def __setstate__(self, state: dict) -> None:
        # Learning states saved before these settings existed trained like their defaults.
        state.setdefault("gradient_steps", 1)
        state.setdefault("max_grad_norm", None)
        super().__setstate__(state)

    def _copy_of_net(self) -> nn.Module:
        target = self.blank_network()
        target.load_state_dict(self.net.state_dict())
        return target.to(self.device).requires_grad_(False)
