"""A study as a researcher writes it down, validated against the envs and algorithms that exist."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from agents.registry import ALGORITHMS, make_agent
from envs import ENVS, study_info

InteractionKind = Literal["feedback", "advice", "both"]
KINDS: dict[str, tuple[str, ...]] = {
    "feedback": ("feedback",),
    "advice": ("advice",),
    "both": ("feedback", "advice"),
}
"""The events each interaction kind lets a participant send (a veto comes with the env)."""


class ConditionSpec(BaseModel):
    """One condition: an env, an algorithm with its hyperparameters, the interaction and pace."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, Field(min_length=1, max_length=100)]
    env: str
    algorithm: str
    hyperparameters: dict[str, Any] = Field(default_factory=dict)
    """Overrides of the algorithm's defaults on the env, e.g. ``{"a": {"alpha": 0.05}}``."""
    interaction: InteractionKind
    veto: bool | None = None
    """Whether the planned step may be vetoed; None: as the env says (the taxi)."""
    step_wait_ms: Annotated[int, Field(ge=1, le=60_000)] | None = None
    """None: the env's default pace."""
    interaction_limit: Annotated[int, Field(ge=0)] | Literal["env"] | None = "env"
    """Interactions per episode; ``"env"``: the env's default; None: unlimited."""
    episodes_per_run: Annotated[int, Field(ge=1, le=1000)] = 7
    runs: Annotated[int, Field(ge=1, le=100)] = 3
    familiarization: bool = True
    resettable: bool = False
    stoppable: bool = False
    countdown_s: Annotated[float, Field(ge=0, le=600)] = 5.0

    @model_validator(mode="after")
    def _check(self) -> ConditionSpec:
        if self.env not in ENVS:
            raise ValueError(f"env: unknown environment {self.env!r}; known: {', '.join(ENVS)}")
        if self.algorithm not in ALGORITHMS:
            raise ValueError(
                f"algorithm: unknown algorithm {self.algorithm!r}; known: {', '.join(ALGORITHMS)}"
            )
        learns = ALGORITHMS[self.algorithm].kinds
        for kind in KINDS[self.interaction]:
            if kind not in learns:
                raise ValueError(
                    f"interaction: {self.algorithm} does not learn from {kind}; "
                    f"it learns from {', '.join(learns) or 'no interaction'}"
                )
        try:
            # Building the agent checks every setting, down to each learner's arguments.
            make_agent(self.algorithm, self.env, self.hyperparameters)
        except (ValueError, TypeError) as err:
            raise ValueError(f"hyperparameters: {err}") from None
        return self

    def resolved(self) -> dict[str, Any]:
        """The condition's columns with the env's defaults filled in."""
        info = study_info(self.env)
        data = self.model_dump()
        if data["step_wait_ms"] is None:
            data["step_wait_ms"] = info.step_wait_ms
        if data["interaction_limit"] == "env":
            data["interaction_limit"] = info.interaction_limit
        return data


class StudySpec(BaseModel):
    """A study: its link, languages, the order of its conditions, and the conditions."""

    model_config = ConfigDict(extra="forbid")

    slug: Annotated[str, Field(pattern=r"^[a-z0-9][a-z0-9-]{0,63}$")]
    name: Annotated[str, Field(min_length=1, max_length=200)]
    description: str = ""
    languages: Annotated[list[Literal["en", "de"]], Field(min_length=1)] = ["en", "de"]
    condition_order: Literal["random", "latin", "fixed"] = "random"
    is_open: bool = True
    conditions: Annotated[list[ConditionSpec], Field(min_length=1)]
