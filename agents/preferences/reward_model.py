"""The reward model r̂(s, a) learned from preference answers (Christiano et al. 2017).

Bradley–Terry: the teacher prefers clip σ¹ over σ² with probability

    P(σ¹ ≻ σ²) = exp Σ_t r̂(s¹_t, a¹_t) / (exp Σ_t r̂(s¹_t, a¹_t) + exp Σ_t r̂(s²_t, a²_t))
               = sigmoid(Σ_t r̂(s¹_t, a¹_t) − Σ_t r̂(s²_t, a²_t)),

and r̂ is fitted by minimising the cross-entropy between these probabilities and the answers'
targets (1, 0, or 0.5 for "equally good"). r̂ has one output per action over the reward features
of the state, as every model of the framework (thesis appendix A): linear (``kind = "linear"``,
weights and a bias per action) or a small network (``"deep"``).

``RewardEnsemble`` holds three such models, each trained on its own bootstrap weighting of the
answers from its own initial parameters, so that where the answers do not pin r̂ down the
members disagree; :mod:`agents.preferences.selection` asks where they disagree most. The reward
the Q learner sees is the members' mean, standardised over the steps of the answered clips
(comparisons fix r̂ only up to an offset, and up to the scale of the teacher's noise).

Training is a plain synchronous method, so the live server's worker runs it off the event loop
like every other update.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import torch
from torch.nn import functional

from agents.networks import build_mlp, make_adam
from agents.preferences.clips import Comparison, Query
from agents.preferences.settings import MODEL_KINDS

ModelKind = Literal["linear", "deep"]


def bradley_terry(left_return: np.ndarray, right_return: np.ndarray) -> np.ndarray:
    """P(left ≻ right) from the clips' summed rewards (Christiano et al. 2017, eq. 1)."""
    return 1.0 / (1.0 + np.exp(-(np.asarray(left_return) - np.asarray(right_return))))


class RewardEnsemble:
    """Three reward models r̂(s, a) fitted to the same answers by the Bradley–Terry likelihood.

    Args:
        n_features: length of the reward features.
        n_actions: number of actions, one output each.
        kind: "linear" or "deep".
        members: models in the ensemble (Christiano et al.: 3).
        lr: Adam step size.
        epochs: passes over the answers per :meth:`train`.
        batch_size: answers per gradient step.
        l2: weight decay of every parameter (keeps r̂ small where no answer constrains it).
        hidden: hidden layer sizes of the deep model.
        seed: seeds the members' initial parameters and the bootstrap weights.
    """

    def __init__(
        self,
        n_features: int,
        n_actions: int,
        kind: ModelKind = "linear",
        members: int = 3,
        lr: float = 0.01,
        epochs: int = 30,
        batch_size: int = 32,
        l2: float = 1e-3,
        hidden: Sequence[int] = (64, 64),
        seed: int = 0,
    ) -> None:
        if kind not in MODEL_KINDS:
            raise ValueError(f"reward model kind must be one of {MODEL_KINDS}, got {kind!r}")
        if members < 1 or epochs < 1 or batch_size < 1:
            raise ValueError("members, epochs and batch_size must be at least 1")
        self.n_features = int(n_features)
        self.n_actions = int(n_actions)
        self.kind: ModelKind = kind
        self.lr, self.epochs, self.batch_size, self.l2 = float(lr), epochs, batch_size, float(l2)
        self.hidden = tuple(hidden) if kind == "deep" else ()
        self.nets = [
            build_mlp(self.n_features, self.n_actions, self.hidden, "relu", seed * 10 + m)
            for m in range(members)
        ]
        self.optimizers = [make_adam(net, self.lr) for net in self.nets]
        self.rng = np.random.default_rng(seed)
        self.comparisons: list[Comparison] = []
        """Every answer that is learned from, in the order given."""
        self.bootstrap = np.zeros((members, 0))
        """Each member's weight of each comparison (Poisson(1) draws: a bootstrap sample)."""
        self.mean, self.std = 0.0, 1.0
        """Mean and spread of r̂ over the answered clips' steps, for :meth:`normalised`."""
        self.n_updates = 0
        self.last_loss = float("nan")
        self._linear: np.ndarray | None = None

    @property
    def members(self) -> int:
        """How many models the ensemble holds."""
        return len(self.nets)

    # -- data ---------------------------------------------------------------------------------

    def add(self, comparison: Comparison) -> bool:
        """Keep an answered query for training; False (nothing kept) for "can't tell"."""
        if comparison.target is None:
            return False
        for clip in (comparison.query.left, comparison.query.right):
            if clip.phis.shape[1] != self.n_features:
                raise ValueError(
                    f"clip features have length {clip.phis.shape[1]}, the model {self.n_features}"
                )
        self.comparisons.append(comparison)
        draws = self.rng.poisson(1.0, (self.members, 1)).astype(np.float64)
        self.bootstrap = np.concatenate([self.bootstrap, draws], axis=1)
        return True

    def _tensors(self) -> dict[str, Any]:
        # Clips may differ in length (an episode ended early): pad, and mask the padding.
        chosen = self.comparisons
        length = max(max(c.query.left.steps, c.query.right.steps) for c in chosen)
        out: dict[str, Any] = {}
        for side in ("left", "right"):
            phis = np.zeros((len(chosen), length, self.n_features), np.float32)
            actions = np.zeros((len(chosen), length), np.int64)
            mask = np.zeros((len(chosen), length), np.float32)
            for i, c in enumerate(chosen):
                clip = getattr(c.query, side)
                phis[i, : clip.steps] = clip.phis
                actions[i, : clip.steps] = clip.actions
                mask[i, : clip.steps] = 1.0
            out[side] = (torch.from_numpy(phis), torch.from_numpy(actions), torch.from_numpy(mask))
        out["target"] = torch.tensor([c.target for c in chosen], dtype=torch.float32)
        return out

    @staticmethod
    def _clip_returns(net: torch.nn.Module, side: tuple[torch.Tensor, ...]) -> torch.Tensor:
        phis, actions, mask = side
        rewards = net(phis).gather(2, actions.unsqueeze(2)).squeeze(2)
        return (rewards * mask).sum(dim=1)

    # -- training -----------------------------------------------------------------------------

    def train(self, epochs: int | None = None) -> float:
        """Fit every member to the answers kept so far; returns the mean loss of the last epoch.

        Each member minimises the bootstrap-weighted cross-entropy of the Bradley–Terry
        probabilities, with weight decay ``l2``. Without answers nothing changes (NaN).
        """
        n = len(self.comparisons)
        if n == 0:
            return float("nan")
        data = self._tensors()
        losses = []
        for m, (net, optimizer) in enumerate(zip(self.nets, self.optimizers, strict=True)):
            weights = torch.tensor(self.bootstrap[m], dtype=torch.float32)
            for _ in range(epochs or self.epochs):
                order = self.rng.permutation(n)
                total = 0.0
                for start in range(0, n, self.batch_size):
                    index = torch.from_numpy(order[start : start + self.batch_size])
                    left = tuple(x[index] for x in data["left"])
                    right = tuple(x[index] for x in data["right"])
                    delta = self._clip_returns(net, left) - self._clip_returns(net, right)
                    w = weights[index]
                    loss = functional.binary_cross_entropy_with_logits(
                        delta, data["target"][index], weight=w, reduction="sum"
                    ) / max(float(w.sum()), 1.0)
                    decay = sum((p * p).sum() for p in net.parameters())
                    optimizer.zero_grad()
                    (loss + self.l2 * decay).backward()
                    optimizer.step()
                    total += float(loss.detach()) * len(index)
            losses.append(total / n)
        self.n_updates += 1
        self.last_loss = float(np.mean(losses))
        self._refresh()
        return self.last_loss

    def _refresh(self) -> None:
        self._linear = None
        if self.kind == "linear":
            with torch.no_grad():
                layers = [net.layers[0] for net in self.nets]
                weight = np.mean([la.weight.numpy() for la in layers], axis=0)
                bias = np.mean([la.bias.numpy() for la in layers], axis=0)
            self._linear = np.concatenate([weight, bias[:, None]], axis=1).astype(np.float64)
        steps = [
            (clip.phis, clip.actions)
            for c in self.comparisons
            for clip in (c.query.left, c.query.right)
        ]
        if steps:
            rewards = self.predict(
                np.concatenate([p for p, _ in steps]), np.concatenate([a for _, a in steps])
            )
            self.mean = float(rewards.mean())
            self.std = float(rewards.std())

    # -- predictions --------------------------------------------------------------------------

    def member_rewards(self, phis: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """r̂ of each member for each (features, action) row: shape (members, rows)."""
        phis = np.atleast_2d(np.asarray(phis, np.float32))
        actions = torch.as_tensor(np.atleast_1d(actions), dtype=torch.int64).unsqueeze(1)
        with torch.no_grad():
            x = torch.from_numpy(phis)
            return np.stack(
                [net(x).gather(1, actions).squeeze(1).numpy() for net in self.nets]
            ).astype(np.float64)

    def predict(self, phis: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The members' mean r̂ for each (features, action) row."""
        return self.member_rewards(phis, actions).mean(axis=0)

    def reward(self, phi: np.ndarray, action: int) -> float:
        """The members' mean r̂(s, a) of one step (the Q learner's path: no torch when linear)."""
        if self._linear is None and self.kind == "linear":
            self._refresh()
        if self._linear is not None:
            row = self._linear[int(action)]
            return float(row[:-1] @ phi + row[-1])
        return float(self.predict(phi, np.array([action]))[0])

    def normalised(self, phi: np.ndarray, action: int) -> float:
        """r̂(s, a) standardised over the answered clips' steps; 0 before any answer."""
        if not self.comparisons or self.std < 1e-8:
            return 0.0
        return (self.reward(phi, action) - self.mean) / self.std

    def preference_probabilities(self, query: Query) -> np.ndarray:
        """Each member's P(left ≻ right) for ``query``: shape (members,)."""
        left = self.member_rewards(query.left.phis, query.left.actions).sum(axis=1)
        right = self.member_rewards(query.right.phis, query.right.actions).sum(axis=1)
        return bradley_terry(left, right)

    # -- learning state -----------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimisers, the answers as plain data, bootstrap weights, RNG, statistics."""
        from agents.preferences.storage import comparisons_to_data

        return {
            "nets": [net.state_dict() for net in self.nets],
            "optimizers": [opt.state_dict() for opt in self.optimizers],
            "comparisons": comparisons_to_data(self.comparisons),
            "bootstrap": self.bootstrap,
            "rng": self.rng.bit_generator.state,
            "mean": self.mean,
            "std": self.std,
            "n_updates": self.n_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`state_dict` of an ensemble with the same settings."""
        from agents.preferences.storage import comparisons_from_data

        if len(state["nets"]) != self.members:
            raise ValueError(f"the state has {len(state['nets'])} members, expected {self.members}")
        for net, saved in zip(self.nets, state["nets"], strict=True):
            net.load_state_dict(saved)
        for opt, saved in zip(self.optimizers, state["optimizers"], strict=True):
            opt.load_state_dict(saved)
        self.comparisons = comparisons_from_data(state["comparisons"])
        bootstrap = np.asarray(state["bootstrap"], np.float64)
        if bootstrap.shape != (self.members, len(self.comparisons)):
            raise ValueError(f"bootstrap weights have shape {bootstrap.shape}")
        self.bootstrap = bootstrap.copy()
        self.rng.bit_generator.state = state["rng"]
        self.mean, self.std = float(state["mean"]), float(state["std"])
        self.n_updates = int(state["n_updates"])
        self._refresh()
