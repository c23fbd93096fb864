"""The neural network models of the deep learners (thesis 3.2, 5.3.3) and what they share.

Every model is an :class:`MLP` from the state features to one value per action, as in the thesis's
Lunar Lander experiments (two hidden layers of 150 and 120 units, no further feature extraction).
:class:`NetworkLearner` is the common part of Double DQN, DeepTAMER and DeepAdvice: the network, its
Adam optimiser, a replay memory and the numpy generator that samples from it.

Threads: importing this module sets torch to one thread (``COACHABLE_TORCH_THREADS`` overrides),
because one thread is best for these sizes (8 inputs, 150/120 hidden units, batch 64) and every
simulation worker and live-session worker runs its own agents. The matrices are too small for a
second thread to gain more than a few percent, and when other processes compete for the cores
the threads wait on each other: single updates then take tens of milliseconds instead of one.
``benchmarks/dqn.py --threads 1 2`` measures it on the machine at hand.

``state_dict`` gives the learning state as the networks' and the optimiser's torch state dicts, the
replay memory's arrays and the replay generator's state, which ``agents.checkpoint`` saves; it
restores to exactly the same parameters, optimiser moments and replay randomness. Copies (a frozen
agent) and format 0 checkpoints go through ``__getstate__``, which pickles the same state dicts.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from agents.replay import ReplayMemory

torch.set_num_threads(int(os.environ.get("COACHABLE_TORCH_THREADS", "1")))

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


class MLP(nn.Module):
    """A fully connected network from ``n_inputs`` features to one value per action."""

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        hidden: Sequence[int] = (150, 120),
        activation: str = "relu",
        generator: torch.Generator | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        self.n_inputs = n_inputs
        self.n_actions = n_actions
        self.hidden = tuple(hidden)
        self.activation = activation
        sizes = (n_inputs, *self.hidden, n_actions)
        layers: list[nn.Module] = []
        for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
            # skip_init: the layers must not draw from torch's global generator.
            layers.append(nn.utils.skip_init(nn.Linear, n_in, n_out))
            if i < len(sizes) - 2:
                layers.append(ACTIVATIONS[activation]())
        self.layers = nn.Sequential(*layers)
        self.reset_parameters(generator)
        self.to(device)

    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Torch's default Linear init, U(+-1/sqrt(fan_in)), drawn from ``generator``."""
        with torch.no_grad():
            for layer in self.layers:
                if isinstance(layer, nn.Linear):
                    bound = 1.0 / math.sqrt(layer.in_features)
                    layer.weight.uniform_(-bound, bound, generator=generator)
                    layer.bias.uniform_(-bound, bound, generator=generator)

    def forward(self, phi: torch.Tensor) -> torch.Tensor:
        """Values of every action for a batch (or a single vector) of features."""
        return self.layers(phi)


def conv_layers(height: int, width: int) -> tuple[tuple[int, int, int], ...]:
    """(channels, kernel, stride) of each convolution for a frame of ``height`` × ``width``.

    The DQN of Mnih et al. (2015) (32 8×8/4, 64 4×4/2, 64 3×3/1) for frames of 36 pixels and
    more; smaller frames, where its first kernel would not fit, get two 3×3 convolutions of
    stride 1 (16 and 32 channels).
    """
    if min(height, width) >= 36:
        return ((32, 8, 4), (64, 4, 2), (64, 3, 1))
    if min(height, width) >= 5:
        return ((16, 3, 1), (32, 3, 1))
    return ((16, 1, 1),)


class ConvNet(nn.Module):
    """Convolutions over a frame, then a fully connected network to one value per action.

    The input is the flat vector of ``agents.frame_features.ImageFeatures`` (channel, row, column
    order); ``image_shape`` is its (channels, height, width). ``hidden`` are the sizes of the
    fully connected layers after the convolutions (Mnih et al.: one of 512).
    """

    def __init__(
        self,
        image_shape: Sequence[int],
        n_actions: int,
        hidden: Sequence[int] = (256,),
        activation: str = "relu",
        generator: torch.Generator | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        channels, height, width = (int(v) for v in image_shape)
        self.image_shape = (channels, height, width)
        self.n_inputs = channels * height * width
        self.n_actions = n_actions
        self.hidden = tuple(hidden)
        self.activation = activation
        convs: list[nn.Module] = []
        c, h, w = channels, height, width
        for out, kernel, stride in conv_layers(height, width):
            convs += [
                nn.utils.skip_init(nn.Conv2d, c, out, kernel, stride),
                ACTIVATIONS[activation](),
            ]
            c, h, w = out, (h - kernel) // stride + 1, (w - kernel) // stride + 1
        self.convs = nn.Sequential(*convs, nn.Flatten())
        self.head = MLP(c * h * w, n_actions, self.hidden, activation, generator, device)
        self.reset_parameters(generator)
        self.to(device)

    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Torch's default init, U(+-1/sqrt(fan_in)), drawn from ``generator``."""
        with torch.no_grad():
            for layer in self.convs:
                if isinstance(layer, nn.Conv2d):
                    fan_in = layer.in_channels * layer.kernel_size[0] * layer.kernel_size[1]
                    bound = 1.0 / math.sqrt(fan_in)
                    layer.weight.uniform_(-bound, bound, generator=generator)
                    layer.bias.uniform_(-bound, bound, generator=generator)
        self.head.reset_parameters(generator)

    def forward(self, phi: torch.Tensor) -> torch.Tensor:
        """Values of every action for a batch (or a single flat frame)."""
        single = phi.dim() == 1
        frames = phi.reshape(-1, *self.image_shape)
        out = self.head(self.convs(frames))
        return out[0] if single else out


def make_network(
    n_inputs: int,
    n_actions: int,
    hidden: Sequence[int],
    activation: str,
    generator: torch.Generator | None,
    device: str | torch.device = "cpu",
    image_shape: Sequence[int] | None = None,
) -> nn.Module:
    """An :class:`MLP`, or a :class:`ConvNet` when the features are frames (``image_shape``)."""
    if image_shape is None:
        return MLP(n_inputs, n_actions, hidden, activation, generator, device)
    network = ConvNet(image_shape, n_actions, hidden, activation, generator, device)
    if network.n_inputs != n_inputs:
        raise ValueError(
            f"image_shape {tuple(image_shape)} holds {network.n_inputs} values, "
            f"but the features have {n_inputs}"
        )
    return network


def build_mlp(
    n_inputs: int,
    n_actions: int,
    hidden: Sequence[int] = (150, 120),
    activation: str = "relu",
    seed: int = 0,
    device: str | torch.device = "cpu",
) -> MLP:
    """An :class:`MLP` whose initial parameters depend on ``seed`` alone, not on the global RNG."""
    generator = torch.Generator(device="cpu").manual_seed(seed)
    return MLP(n_inputs, n_actions, hidden, activation, generator=generator, device=device)


def build_network(
    n_inputs: int,
    n_actions: int,
    hidden: Sequence[int],
    activation: str,
    seed: int,
    device: str | torch.device = "cpu",
    image_shape: Sequence[int] | None = None,
) -> nn.Module:
    """:func:`make_network` with initial parameters that depend on ``seed`` alone."""
    generator = torch.Generator(device="cpu").manual_seed(seed)
    return make_network(n_inputs, n_actions, hidden, activation, generator, device, image_shape)


def make_adam(network: nn.Module, lr: float) -> torch.optim.Adam:
    """Adam over the network's parameters; the fused kernel where torch has one (faster on CPU)."""
    device = next(network.parameters()).device
    return torch.optim.Adam(network.parameters(), lr=lr, fused=device.type in ("cpu", "cuda"))


class NetworkLearner:
    """A network trained by Adam on data from a replay memory; the base of the deep learners.

    The network is an MLP, or a :class:`ConvNet` when ``image_shape`` says the features are
    frames."""

    # Attribute names of the MLPs that are saved as state dicts; Adam trains ``net``.
    _networks: tuple[str, ...] = ("net",)
    # Counters of the subclasses that belong to the learning state.
    _counters: tuple[str, ...] = ()

    def __init__(
        self,
        n_inputs: int,
        n_actions: int,
        memory: ReplayMemory,
        lr: float,
        hidden: Sequence[int],
        activation: str,
        seed: int,
        device: str | torch.device,
        image_shape: Sequence[int] | None = None,
    ) -> None:
        self.n_inputs = n_inputs
        self.image_shape = None if image_shape is None else tuple(int(v) for v in image_shape)
        self.n_actions = n_actions
        self.lr = lr
        self.hidden = tuple(hidden)
        self.activation = activation
        self.device = torch.device(device)
        self.net = build_network(
            n_inputs, n_actions, self.hidden, activation, seed, self.device, self.image_shape
        )
        self.optimizer = make_adam(self.net, lr)
        self.memory = memory
        self.rng = np.random.default_rng(seed)
        self.n_gradient_steps = 0
        self.last_loss = float("nan")  # loss of the latest gradient step, for logging

    def values(self, phi: np.ndarray) -> np.ndarray:
        """The network's value of every action in the state with features ``phi``."""
        with torch.no_grad():
            out = self.net(self.tensor(phi))
        return out.cpu().numpy().astype(np.float64)

    def begin_episode(self) -> None:
        """Nothing belongs to one episode only: the replay memory spans episodes."""

    def tensor(self, array: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """``array`` as a tensor on the learner's device."""
        return torch.as_tensor(array, dtype=dtype, device=self.device)

    def step(self, loss: torch.Tensor, max_grad_norm: float | None = None) -> float:
        """One Adam step on ``loss``; returns the loss value before the step.

        With ``max_grad_norm`` the gradient of all parameters together is scaled down to at most
        that Euclidean norm first (as stable-baselines3's DQN does, at 10 by default).
        """
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self.net.parameters(), max_grad_norm)
        self.optimizer.step()
        self.n_gradient_steps += 1
        self.last_loss = loss.item()
        return self.last_loss

    def state_dict(self) -> dict[str, Any]:
        """Networks and optimiser (torch state dicts), memory, replay generator and counters."""
        state: dict[str, Any] = {name: getattr(self, name).state_dict() for name in self._networks}
        state["optimizer"] = self.optimizer.state_dict()
        state["memory"] = self.memory.state_dict()
        state["rng"] = self.rng.bit_generator.state
        state["n_gradient_steps"] = self.n_gradient_steps
        state["last_loss"] = self.last_loss
        for name in self._counters:
            state[name] = getattr(self, name)
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Take the learning state of a saved learner with the same configuration."""
        for name in self._networks:
            try:
                getattr(self, name).load_state_dict(state[name])
            except RuntimeError as error:  # torch's word for keys or shapes that do not fit
                raise ValueError(f"{name}: {error}") from None
        self.optimizer.load_state_dict(state["optimizer"])
        self.memory.load_state_dict(state["memory"])
        self.rng.bit_generator.state = state["rng"]
        for name in ("n_gradient_steps", *self._counters):
            if not isinstance(state[name], int):
                raise ValueError(f"{name} must be an int, got {state[name]!r}")
            setattr(self, name, state[name])
        self.last_loss = float(state["last_loss"])

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for name in self._networks:
            state[name] = state[name].state_dict()
        state["optimizer"] = self.optimizer.state_dict()
        state["device"] = str(self.device)
        return state

    def blank_network(self) -> nn.Module:
        """A network of this learner's shape whose parameters are about to be overwritten (a
        throwaway generator keeps torch's global RNG)."""
        return make_network(
            self.n_inputs,
            self.n_actions,
            self.hidden,
            self.activation,
            torch.Generator(),
            image_shape=self.image_shape,
        )

    def __setstate__(self, state: dict) -> None:
        state.setdefault("image_shape", None)  # saved before frames had networks of their own
        self.__dict__.update(state)
        self.device = torch.device(state["device"])
        for name in self._networks:
            network = self.blank_network()
            network.load_state_dict(state[name])
            network.to(self.device)
            network.requires_grad_(name == "net")
            setattr(self, name, network)
        self.optimizer = make_adam(self.net, self.lr)
        self.optimizer.load_state_dict(state["optimizer"])
