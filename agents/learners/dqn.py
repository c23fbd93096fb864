"""Q from the environment's reward with a neural network: Double DQN (thesis 2.2.1, 3.2.1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.nn import functional

from agents.networks import MLP, NetworkLearner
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

    Args:
        n_inputs: length of the feature vector (the raw state for Lunar Lander).
        n_actions: number of discrete actions, one network output each.
        lr: Adam step size (thesis 5.3.3: 1e-3).
        gamma: discount factor (thesis 5.3.3: 0.99).
        batch_size: transitions N per gradient step (thesis 5.3.3: 64).
        memory_size: transitions the replay memory holds before it overwrites the oldest.
        target_update: Q' = Q after every ``target_update``-th gradient step (thesis 5.3.3: 25).
        learning_starts: transitions in the memory before the first gradient step (default
            ``batch_size``, the least a batch can be drawn from).
        train_every: one gradient step per ``train_every`` transitions.
        hidden: hidden layer sizes (thesis 5.3.3: 150 and 120).
        seed: seeds the initial parameters and the replay sampling.
        loss: ``"mse"`` as in the thesis, or ``"huber"`` (smooth L1, as in many DQN codes).
        device: torch device of the networks.
        activation: hidden layer activation.
    """

    _networks = ("net", "target_net")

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
        hidden: Sequence[int] = (150, 120),
        seed: int = 0,
        loss: str = "mse",
        device: str | torch.device = "cpu",
        activation: str = "relu",
    ) -> None:
        learning_starts = batch_size if learning_starts is None else learning_starts
        if learning_starts < batch_size:
            raise ValueError(f"learning_starts ({learning_starts}) < batch_size ({batch_size})")
        if batch_size > memory_size:
            raise ValueError(f"batch_size ({batch_size}) > memory_size ({memory_size})")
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
        super().__init__(n_inputs, n_actions, memory, lr, hidden, activation, seed, device)
        self.gamma = gamma
        self.batch_size = batch_size
        self.target_update = target_update
        self.learning_starts = learning_starts
        self.train_every = train_every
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
        """Store the transition and, once the memory holds enough, take one gradient step.

        ``action_next`` is not used: Double DQN is off-policy. ``terminal`` must be True only when
        the episode ended in the environment (termination), not when it was cut off by a time limit.
        """
        self.memory.push(
            phi=phi, action=action, reward=reward, phi_next=phi_next, done=float(terminal)
        )
        self.n_transitions += 1
        if len(self.memory) >= self.learning_starts and self.n_transitions % self.train_every == 0:
            self.train_on(self.memory.sample(self.batch_size, self.rng))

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
        """One gradient step on the error between Q(s_i, a_i) and t_i (thesis 3.2.1); returns it."""
        targets = self.td_targets(batch)
        actions = self.tensor(batch["action"], torch.int64).unsqueeze(1)
        q = self.net(self.tensor(batch["phi"])).gather(1, actions).squeeze(1)
        loss = self.step(LOSSES[self.loss](q, targets))
        if self.n_gradient_steps % self.target_update == 0:
            self.target_net.load_state_dict(self.net.state_dict())
        return loss

    def _copy_of_net(self) -> MLP:
        target = MLP(self.n_inputs, self.n_actions, self.hidden, self.activation, torch.Generator())
        target.load_state_dict(self.net.state_dict())
        return target.to(self.device).requires_grad_(False)
