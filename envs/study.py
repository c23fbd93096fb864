"""What a Coachable environment carries beyond gymnasium: study metadata, planned-action overlay.

A live study needs more from an environment than ``step`` and ``render``: the buttons and keys a
participant uses, the pace of the steps, how many interactions an episode allows, and where on the
frame the agent's planned action is drawn. Each env class states this once, as ``study``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal


@dataclass(frozen=True)
class ActionInfo:
    """One action as a participant meets it: a button, its label, its keys."""

    name: str
    """Stable identifier used in the protocol and the data, e.g. ``"left"``."""
    label: dict[str, str]
    """Button label per language code, e.g. ``{"en": "Left", "de": "Links"}``."""
    glyph: str
    """A text glyph for the button, e.g. ``"←"``, or ``"•"`` for the no-op."""
    icon: str
    """Icon name for the web page, e.g. ``"arrow-left"``, ``"dot"``."""
    keys: tuple[str, ...] = ()
    """``KeyboardEvent.key`` values that advise this action, e.g. ``("ArrowLeft",)``."""
    noop: bool = False
    """True for the action that does nothing (no acceleration, no engine)."""


@dataclass(frozen=True)
class StudyInfo:
    """The study metadata of one environment."""

    name: str
    """Short name used on the command line and in study files, e.g. ``"mountain_car"``."""
    env_id: str
    """The gymnasium id, e.g. ``"coachable/MountainCar-v0"``."""
    title: dict[str, str]
    """Display name per language code."""
    actions: tuple[ActionInfo, ...]
    step_wait_ms: int
    """Default time between two executed actions in a live study."""
    max_steps: int
    """Steps after which an episode is truncated."""
    step_wait_variants_ms: tuple[int, ...] = ()
    """Other paces a study may pick, e.g. the taxi's fast variant (800 ms)."""
    interaction_limit: int | None = None
    """Default number of interactions a participant may give per episode (None: unlimited)."""
    has_success: bool = False
    """True when ``info["success"]`` tells at an episode's end whether it succeeded."""
    veto: bool = False
    """True when a participant may veto the planned step (the taxi)."""
    feedback_keys: dict[str, tuple[str, ...]] = field(
        default_factory=lambda: {"good": ("ArrowUp", "+"), "bad": ("ArrowDown", "-")}
    )
    """``KeyboardEvent.key`` values for good and bad feedback."""
    success: str | None = None
    """The rule that tells an episode of a gymnasium env succeeded, e.g. ``"reward>0"`` or
    ``"terminated"`` (``envs.success``); None for the thesis's envs, which say so themselves."""
    action_values: tuple[tuple[float, ...], ...] | None = None
    """For a discretised continuous action space: the continuous action each action stands for
    (one value per dimension), so stored data maps back to what the env executed."""
    features: dict[str, Any] | None = None
    """A feature configuration (``agents.features``) the linear learners use instead of the
    one chosen from the observation space."""
    deep_features: dict[str, Any] | None = None
    """A feature configuration the deep learners use instead of the chosen one."""
    observation_low: tuple[float, ...] | None = None
    """Lower ends of the (flattened) observation's ranges for features; None: from the space,
    and for unbounded dimensions from a short random rollout."""
    observation_high: tuple[float, ...] | None = None
    """Upper ends of the observation's ranges, as ``observation_low``."""

    @property
    def n_actions(self) -> int:
        """How many actions a participant can advise."""
        return len(self.actions)

    def action_index(self, name: str) -> int:
        """The index of the action called ``name``; ValueError names the valid ones."""
        for i, action in enumerate(self.actions):
            if action.name == name:
                return i
        valid = ", ".join(a.name for a in self.actions)
        raise ValueError(f"{self.name} has no action {name!r}; its actions are: {valid}")

    @property
    def noop_action(self) -> int | None:
        """The index of the no-op action, if the env has one."""
        return next((i for i, a in enumerate(self.actions) if a.noop), None)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict, as the web page receives it."""
        return asdict(self)


OverlayKind = Literal["arrows", "segments"]


@dataclass(frozen=True)
class Overlay:
    """Where and what to draw for the planned action, in frame pixel coordinates.

    ``arrows``: one arrow per slot around the anchor (slots name directions ``up``, ``right``,
    ``down``, ``left``), the planned one lit. ``segments``: a box centred at the anchor, split into
    one segment per slot from left to right, the planned one lit (Mountain Car's box under the car).
    """

    kind: OverlayKind
    x: int
    y: int
    size: int
    """arrows: distance from the anchor to each arrow; segments: the box's width."""
    slots: tuple[str, ...]
    lit: int | None
    """The slot of the planned action; None when nothing is planned or the no-op has no slot."""

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict for the frame message (built field by field: ``asdict``'s deep
        copy was a tenth of a live step's cost in the worker)."""
        return {
            "kind": self.kind,
            "x": int(self.x),
            "y": int(self.y),
            "size": int(self.size),
            "slots": list(self.slots),
            "lit": self.lit,
        }
