"""A study as a researcher writes it down, validated against the envs and algorithms that exist."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from agents.registry import ALGORITHMS, make_agent
from agents.space_defaults import FeatureError
from envs import EnvError, EnvSpec, resolve_env
from server.forms.schema import Form, Text, templates

InteractionKind = Literal["feedback", "advice", "both", "preference"]
Kind = Literal["feedback", "advice", "preference"]
KINDS: dict[str, tuple[str, ...]] = {
    "feedback": ("feedback",),
    "advice": ("advice",),
    "both": ("feedback", "advice"),
    "preference": ("preference",),
}
"""The events each interaction kind lets a participant send (a veto comes with the env)."""


def interaction_kinds(interaction: str) -> tuple[str, ...]:
    """The kinds of an interaction as stored: a name of ``KINDS`` or kinds joined by "+"
    (``feedback+preference``)."""
    return KINDS.get(interaction) or tuple(interaction.split("+"))


Playout = Literal["adaptive", "off"]
"""How the training page paints the frames it is sent (``ConditionSpec.playout``)."""


def _numbers(value: Any, path: str) -> Iterator[tuple[str, float]]:
    """Every float in nested settings, with its dotted path."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _numbers(item, f"{path}.{key}")
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            yield from _numbers(item, f"{path}[{i}]")
    elif isinstance(value, float):
        yield path, value


class ConditionSpec(BaseModel):
    """One condition: an env, an algorithm with its hyperparameters, the interaction and pace."""

    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, Field(min_length=1, max_length=100)]
    env: Annotated[str, Field(min_length=1, max_length=200)]
    """One of the thesis's four (``mountain_car``, ...) or a gymnasium id, ``"module:EnvId"``
    when a package registers it (``"minigrid:MiniGrid-DoorKey-5x5-v0"``, ``"CartPole-v1"``)."""
    env_kwargs: dict[str, Any] = Field(default_factory=dict)
    """Keywords of ``gymnasium.make`` (``[conditions.env_kwargs]``)."""
    env_study: dict[str, Any] = Field(default_factory=dict)
    """What the page and the teacher need that gymnasium does not say
    (``[conditions.env_study]``: labels, keys, pace, success, discretisation;
    docs/environments.md lists every field)."""
    oracle: Annotated[str, Field(min_length=1, max_length=1000)] | None = None
    """Who teaches the condition's simulated participants (``coachable pilot``): a policy as
    ``"module:callable"`` (``"envs.teachers.cartpole_policy:balance"``), a model file (``.zip``:
    a Coachable checkpoint or a stable-baselines3 model) or one of the four env names, whose
    oracle then teaches this env; None: the env's own oracle (the four have one)."""
    oracle_actions: list[list[float]] | None = None
    """The continuous action each of the oracle's actions stands for, when they are not the
    env's own: the Mountain Car oracle's left, none, right on a discretised throttle as
    ``[[-1.0], [0.0], [1.0]]``; its advice is the env's action nearest to that point."""
    algorithm: str
    hyperparameters: dict[str, Any] = Field(default_factory=dict)
    """Overrides of the algorithm's defaults on the env, e.g. ``{"a": {"alpha": 0.05}}``."""
    interaction: InteractionKind | None = None
    """What the participant teaches with; or ``kinds`` for a combination."""
    kinds: Annotated[list[Kind], Field(min_length=1)] | None = None
    """A combination of interaction kinds, e.g. ``["feedback", "preference"]``."""
    preferences: dict[str, Any] | None = None
    """The query settings of a condition with preferences (``every``, ``queries``, ``budget``,
    ``clip_steps``, ``selection``, ``when``, ...: ``agents.preferences.settings``), merged
    into the algorithm's ``preferences`` hyperparameters."""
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
    playout: Playout = "adaptive"
    """How the training page paints the frames: ``adaptive``, each at the server's send time plus
    a delay that covers the network's recent jitter (a steady pace behind a jittery network);
    ``off``, each as soon as it arrives."""
    playout_max_ms: Annotated[int, Field(ge=0, le=60_000)] | None = None
    """The most ``adaptive`` delays a frame, ms; None: one step wait."""

    @property
    def env_spec(self) -> EnvSpec:
        """The checked env reference of ``env``, ``env_kwargs`` and ``env_study``."""
        return resolve_env(self.env, self.env_kwargs, self.env_study)

    @model_validator(mode="after")
    def _check(self) -> ConditionSpec:
        try:
            env = self.env_spec  # names the field at fault: env, env_kwargs or env_study.KEY
        except EnvError as err:
            raise ValueError(str(err)) from None
        if self.algorithm not in ALGORITHMS:
            raise ValueError(
                f"algorithm: unknown algorithm {self.algorithm!r}; known: {', '.join(ALGORITHMS)}"
            )
        if (self.interaction is None) == (self.kinds is None):
            raise ValueError(
                "interaction: give either interaction (feedback, advice, both, preference) "
                'or kinds (a combination, e.g. kinds = ["feedback", "preference"])'
            )
        if self.kinds is not None and len(set(self.kinds)) != len(self.kinds):
            raise ValueError(f"kinds: each kind once, got {self.kinds}")
        algorithm = ALGORITHMS[self.algorithm]
        learns = algorithm.kinds + (("preference",) if algorithm.preferences else ())
        for kind in self.kind_list():
            if kind not in learns:
                raise ValueError(
                    f"interaction: {self.algorithm} does not learn from {kind}; "
                    f"it learns from {', '.join(learns) or 'no interaction'}"
                )
        _check_oracle(self.oracle, self.oracle_actions, env)
        for path, value in _numbers(self.hyperparameters, "hyperparameters"):
            if not math.isfinite(value):
                raise ValueError(f"{path}: must be a finite number, got {value}")
        if self.preferences is not None:
            if "preference" not in self.kind_list():
                raise ValueError(
                    'preferences: query settings need interaction = "preference" or '
                    '"preference" among the kinds'
                )
            from agents.preferences.settings import PreferenceSettings

            try:
                PreferenceSettings.from_config(self.merged_preferences())
            except (ValueError, TypeError) as err:
                raise ValueError(str(err)) from None
        try:
            # Building the agent checks every setting, down to each learner's arguments, and
            # whether the learners can take the env's observations at all.
            make_agent(self.algorithm, env, self.agent_hyperparameters())
        except (EnvError, FeatureError) as err:  # they name their field themselves
            raise ValueError(str(err)) from None
        except (ValueError, TypeError) as err:
            raise ValueError(f"hyperparameters: {err}") from None
        return self

    def kind_list(self) -> tuple[str, ...]:
        """The kinds of interaction the participant may send."""
        if self.kinds is not None:
            return tuple(self.kinds)
        return KINDS[self.interaction or "feedback"]

    def merged_preferences(self) -> dict[str, Any]:
        """The ``preferences`` hyperparameters with the condition's query settings over them."""
        return {**self.hyperparameters.get("preferences", {}), **(self.preferences or {})}

    def agent_hyperparameters(self) -> dict[str, Any]:
        """The hyperparameters the agent is built with (the query settings merged in)."""
        if self.preferences is None:
            return self.hyperparameters
        return {**self.hyperparameters, "preferences": self.merged_preferences()}

    def stored_interaction(self) -> str:
        """The interaction column: a name of ``KINDS``, or the kinds joined by "+"."""
        if self.interaction is not None:
            return self.interaction
        kinds = self.kind_list()
        named = next((name for name, ks in KINDS.items() if ks == kinds), None)
        return named or "+".join(kinds)

    def resolved(self) -> dict[str, Any]:
        """The condition's columns with the env's defaults filled in."""
        info = self.env_spec.study
        data = self.model_dump(exclude={"kinds", "preferences"})
        data["env_kwargs"] = data["env_kwargs"] or None
        data["env_study"] = data["env_study"] or None
        data["interaction"] = self.stored_interaction()
        data["hyperparameters"] = self.agent_hyperparameters()
        if data["step_wait_ms"] is None:
            data["step_wait_ms"] = info.step_wait_ms
        if data["interaction_limit"] == "env":
            data["interaction_limit"] = info.interaction_limit
        return data


def _check_oracle(oracle: str | None, actions: list[list[float]] | None, env: EnvSpec) -> None:
    """The condition's oracle builds and answers on a start state; errors name the field."""
    if oracle is None:
        if actions is not None:
            raise ValueError(
                "oracle_actions: maps an oracle's actions onto the env's, but the condition "
                "names no oracle; add oracle = ... or remove oracle_actions"
            )
        return
    from envs.teachers import make_oracle

    made = env.make(render_mode=None)
    try:
        # One answer on a start state: an oracle whose actions do not fit the env fails now.
        make_oracle(oracle, actions, field="oracle").advice(made, made.reset(seed=0)[0])
    except (TypeError, ValueError) as err:
        message = str(err)
        raise ValueError(
            message if message.startswith("oracle") else f"oracle: {message}"
        ) from None
    finally:
        made.close()


UrlParameter = Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_]{0,39}$")]
"""The name of a study link's parameter, e.g. ``cohort``."""
QuestionnaireName = Literal["demographics", "impression", "final"]
"""The questionnaires of the flow a study may replace with its own."""


class EvaluationSpec(BaseModel):
    """How each training run's learned model is evaluated after the run (thesis 5.3.1)."""

    model_config = ConfigDict(extra="forbid")

    episodes: Annotated[int, Field(ge=0, le=10_000)] = 100
    """Episodes played without interaction; 0: no evaluation."""
    model: Literal["q", "fused"] = "q"
    """``q``: the reward model alone, as in the thesis; ``fused``: the policy used in training
    (the only choice for algorithms without a reward model)."""


class CheckSpec(BaseModel):
    """The pre-session check: a page before the training that measures the participant's
    connection and display and screens out those outside the limits (off by default).

    The server pings the page (round trip, jitter, clock offset) and streams ``seconds`` of
    frames of the study's first condition at its step wait; the page paints each frame at the
    next display refresh and reports its paint time and its refresh rate
    (``server/participants/check.py``).
    """

    model_config = ConfigDict(extra="forbid")

    enabled: bool = False
    """Whether the participant's flow has the check page (after the consent)."""
    seconds: Annotated[float, Field(ge=1, le=30)] = 3.0
    """Seconds of frames streamed (after one second of pings alone)."""
    max_rtt_ms: Annotated[float, Field(gt=0, le=60_000)] = 300.0
    """The most the median round trip to the server may take, ms."""
    max_jitter_ms: Annotated[float, Field(ge=0, le=60_000)] = 50.0
    """The most the round trips may vary: the mean difference between consecutive ones, ms."""
    min_refresh_hz: Annotated[float, Field(ge=0, le=1000)] = 50.0
    """The slowest display refresh rate taken, Hz (0: any)."""
    max_late_frames_percent: Annotated[float, Field(ge=0, le=100)] = 10.0
    """The most frames, in percent of those due, that may be painted late (more than one step
    wait after their time, beyond the smallest delay of all) or not at all."""


class StudySpec(BaseModel):
    """A study: its link, languages, texts, forms, the order of its conditions, the conditions."""

    model_config = ConfigDict(extra="forbid")

    slug: Annotated[str, Field(pattern=r"^[a-z0-9][a-z0-9-]{0,63}$")]
    name: Annotated[str, Field(min_length=1, max_length=200)]
    """The researcher's name for the study (dashboard, results, export); participants never
    see it: their pages show ``title``."""
    title: Text | None = None
    """The study's title as participants see it, per language (``{ en = "…", de = "…" }``);
    None: the neutral "A study on teaching a computer" in the participant's language."""
    description: str | Text = ""
    """A plain string: the researcher's note on the study, shown in the dashboard only. Per
    language (``{ en = "…", de = "…" }``): what participants read under the title on the
    study link's first page."""
    languages: Annotated[list[Literal["en", "de"]], Field(min_length=1)] = ["en", "de"]
    condition_order: Literal["random", "latin", "fixed"] = "random"
    is_open: bool = True
    participant_cap: Annotated[int, Field(ge=1)] | None = None
    """The most participants who may join; None: no cap."""
    consent: Text | None = None
    """The information and consent text per language (paragraphs separated by blank lines);
    None: the thesis's text from the message catalog."""
    questionnaires: dict[QuestionnaireName, str | Form] = Field(default_factory=dict)
    """Replacements of the flow's forms: a shipped template's name or a whole form."""
    completion_code: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")] | None = None
    """Shown on the thank-you page (e.g. a recruiting platform's completion code)."""
    redirect_url: Annotated[str, Field(pattern=r"^https?://\S+$", max_length=2000)] | None = None
    """Where the thank-you page sends the participant; ``{code}`` and ``{pid}`` are replaced
    by the participant's ID code and recruiting-platform id, ``{PROLIFIC_PID}``,
    ``{SESSION_ID}``, ``{workerId}``, ... by the link's parameters kept with the participant."""
    url_parameters: Annotated[list[UrlParameter], Field(max_length=20)] = Field(
        default_factory=list
    )
    """Parameters of the study link to keep with each participant (and to fill into the
    redirects as ``{name}``) beyond Prolific's ``PROLIFIC_PID``, ``STUDY_ID``, ``SESSION_ID``
    and MTurk's ``workerId``, ``assignmentId``, ``hitId``, which are always kept."""
    screen_out_code: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")] | None = None
    """Shown to a participant who is screened out: consent refused, a failed attention check
    (a question with ``screen_out = true``), a connection unfit for the training."""
    screen_out_url: Annotated[str, Field(pattern=r"^https?://\S+$", max_length=2000)] | None = None
    """Where a screened-out participant is sent; placeholders as in ``redirect_url``."""
    fullscreen: bool = False
    """Ask the participant to go fullscreen before training (leaving it is recorded anyway)."""
    pause_when_hidden: bool = False
    """Pause the episode while the participant's training page is hidden (another tab, the
    window minimised) and go on when it is shown again; the pauses are stored with the
    attention events (hiding the page is recorded either way)."""
    evaluation: EvaluationSpec = Field(default_factory=EvaluationSpec)
    check: CheckSpec = Field(default_factory=CheckSpec)
    """The pre-session check of connection and display (``[check]``); off unless enabled."""
    conditions: Annotated[list[ConditionSpec], Field(min_length=1)]

    @model_validator(mode="after")
    def _check_texts(self) -> StudySpec:
        texts = {"consent": self.consent, "title": self.title}
        if isinstance(self.description, dict):
            texts["description"] = self.description
        for field, text in texts.items():
            missing = sorted(set(self.languages) - text.keys()) if text is not None else []
            if missing:
                raise ValueError(f"{field}: no text in {', '.join(missing)}")
        if "final" in self.questionnaires and len(self.conditions) < 2:
            # The final form compares the conditions; a study of one never shows it.
            raise ValueError(
                "questionnaires.final: the final form compares the conditions and is shown only "
                "in a study of two or more; this study has one condition"
            )
        known = templates()
        for name, form in self.questionnaires.items():
            if isinstance(form, str):
                if form not in known:
                    raise ValueError(
                        f"questionnaires.{name}: no form template {form!r}; "
                        f"known: {', '.join(known)}"
                    )
                continue
            missing = sorted(set(self.languages) - set(form.languages))
            if missing:
                raise ValueError(f"questionnaires.{name}: no text in {', '.join(missing)}")
        return self
