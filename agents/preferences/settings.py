"""The settings of a preference algorithm: the reward model, how Q uses it, when to ask.

They are the ``preferences`` table of an algorithm's configuration (``agents.registry``), e.g.
in an experiment file ``preferences = { every = 2, budget = 40, selection = "random" }``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

from envs.typos import did_you_mean

MODEL_KINDS = ("linear", "deep")
"""The kinds of reward model: weights and a bias per action, or a small network."""
SELECTIONS = ("random", "disagreement")
"""How a query's pair is chosen (agents.preferences.selection)."""
RewardUse = Literal["replace", "add"]
WHEN = ("between", "countdown")


@dataclass(frozen=True)
class PreferenceSettings:
    """How a preference algorithm learns r̂ and asks for comparisons; defaults documented."""

    reward: RewardUse = "replace"
    """What Q learns from: "replace" (r̂ alone, ``preference``) or "add" (the env's reward plus
    r̂, ``sim_preference``)."""
    weight: float = 1.0
    """Scale of the standardised r̂ in the reward Q sees."""
    offset: float = -1.0
    """With "replace": added to the standardised r̂, a cost per step like the envs' -1 (the
    answers fix r̂ only up to a constant, and a positive one would teach Q to delay the end)."""
    features: dict[str, Any] | None = None
    """Reward features; None: the features of the environment's feedback model (the RBFs of the
    grids and Mountain Car, the normalised state of Lunar Lander)."""
    model: str = "linear"
    """r̂: "linear" (weights and a bias per action) or "deep" (a small network)."""
    members: int = 3
    """Models in the ensemble."""
    lr: float = 0.01
    """Adam step size of the reward models."""
    epochs: int = 10
    """Passes over the answers each time answers arrive."""
    batch_size: int = 64
    """Answers per gradient step."""
    l2: float = 1e-3
    """Weight decay of the reward models."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layers of the deep reward model."""
    every: int = 1
    """Ask after every k-th episode."""
    queries: int = 1
    """Queries asked each time."""
    budget: int | None = 50
    """Queries per run; None: unlimited."""
    clip_steps: int = 20
    """Steps per clip (at 68 ms per step on Mountain Car, 1.4 s; 10 s on the gridworld)."""
    selection: str = "disagreement"
    """How the pair is chosen: "disagreement" (ensemble variance) or "random"."""
    candidates: int = 20
    """Candidate pairs drawn for each query."""
    recent: int = 5
    """Clips are drawn from this many most recent episodes."""
    when: str = "between"
    """When the page shows a query: "between" episodes or during the next "countdown"."""

    def __post_init__(self) -> None:
        def fail(name: str, expected: str) -> ValueError:
            value = getattr(self, name)
            return ValueError(f"preferences.{name}: expected {expected}, got {value!r}")

        if self.reward not in ("replace", "add"):
            raise fail("reward", '"replace" or "add"')
        if self.model not in MODEL_KINDS:
            raise fail("model", " or ".join(f'"{k}"' for k in MODEL_KINDS))
        if self.selection not in SELECTIONS:
            raise fail("selection", " or ".join(f'"{k}"' for k in SELECTIONS))
        if self.when not in WHEN:
            raise fail("when", " or ".join(f'"{k}"' for k in WHEN))
        counts = ("members", "epochs", "batch_size", "every", "queries", "clip_steps")
        for name in (*counts, "candidates", "recent"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise fail(name, "an integer >= 1")
        if self.budget is not None and (not isinstance(self.budget, int) or self.budget < 0):
            raise fail("budget", "an integer >= 0 or none")
        for name in ("weight", "lr", "l2", "offset"):
            if isinstance(getattr(self, name), bool) or not isinstance(
                getattr(self, name), int | float
            ):
                raise fail(name, "a number")
        if self.lr <= 0 or self.l2 < 0:
            raise fail("lr" if self.lr <= 0 else "l2", "a positive number")

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> PreferenceSettings:
        """Settings from a ``preferences`` table; an unknown key names the valid ones."""
        valid = [f.name for f in fields(cls)]
        for key in cfg:
            if key not in valid:
                hint = did_you_mean(key, valid)
                raise ValueError(f"preferences: unknown setting {key!r}{hint}; valid: {valid}")
        cfg = dict(cfg)
        if "hidden" in cfg:
            cfg["hidden"] = tuple(cfg["hidden"])
        return cls(**cfg)

    def to_config(self) -> dict[str, Any]:
        """The settings as a ``preferences`` table."""
        data = asdict(self)
        data["hidden"] = list(self.hidden)
        return data

    def model_settings(self) -> dict[str, Any]:
        """The keyword arguments of :class:`~agents.preferences.reward_model.RewardEnsemble`."""
        return {
            "kind": self.model,
            "members": self.members,
            "lr": self.lr,
            "epochs": self.epochs,
            "batch_size": self.batch_size,
            "l2": self.l2,
            "hidden": self.hidden,
        }


def preference_config(reward: str, feedback_features: dict[str, Any]) -> dict[str, Any]:
    """The default ``preferences`` table of an algorithm that uses r̂ by ``reward``."""
    return PreferenceSettings(reward=reward, features=feedback_features).to_config()  # type: ignore[arg-type]
