"""The study data as tables: what a researcher analyses and what a resumed session needs.

Times named ``t_*`` are seconds on the server's clock (Unix epoch, advanced by the monotonic
clock); ``t_browser`` and ``t_shown_browser`` keep the browser's raw timestamps in seconds on the
browser's clock. ``created_at``-style columns are wall-clock datetimes in UTC.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Dialect,
    Double,
    ForeignKey,
    Integer,
    LargeBinary,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    """The current wall-clock time in UTC, for row timestamps."""
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """A wall-clock time that every database gives back as the same instant, in UTC.

    SQLite keeps no time zone: it would store an aware time's local digits and return them
    naive. PostgreSQL keeps the instant but returns it in the session's time zone. So times go
    in as UTC and come out tagged (SQLite) or converted (PostgreSQL) to UTC; a naive time is
    taken to be UTC already.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None or value.tzinfo is None:
            return value
        return value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class RowId(TypeDecorator[int]):
    """A row's id, or a reference to one: an integer the database hands out from 1 upwards.

    An id from outside (a URL, a form) may be any integer, but the column holds 32 bits on
    PostgreSQL and 64 on SQLite; beyond that the query fails (PostgreSQL: "integer out of
    range", SQLite: ``OverflowError``) instead of finding nothing. No row has such an id, so it
    is clamped into the column's range, whose ends no row reaches either: a lookup finds
    nothing, as for any other missing id, and a comparison keeps its sense.
    """

    impl = Integer
    cache_ok = True

    def process_bind_param(self, value: int | None, dialect: Dialect) -> int | None:
        if not isinstance(value, int):
            return value
        bound = 2**63 if dialect.name == "sqlite" else 2**31
        return min(max(value, -bound), bound - 1)


class Base(DeclarativeBase):
    """The declarative base of every table."""

    type_annotation_map = {
        dict[str, Any]: JSON,
        list[Any]: JSON,
        datetime: UTCDateTime,
        float: Double,
        int: RowId,
    }


class Study(Base):
    """A user study: its link, languages, conditions and how conditions are ordered."""

    __tablename__ = "study"

    id: Mapped[int] = mapped_column(primary_key=True)
    slug: Mapped[str] = mapped_column(String(64), unique=True)
    name: Mapped[str] = mapped_column(String(200))
    """The researcher's name of the study; participants see ``title``."""
    title: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    """The participants' title per language; None: the catalog's neutral ``app.study_title``."""
    description: Mapped[str] = mapped_column(Text, default="")
    """The researcher's note on the study (a study file's plain-string ``description``)."""
    description_texts: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    """The participants' description per language (a study file's ``description`` table)."""
    source_toml: Mapped[str | None] = mapped_column(Text, nullable=True)
    """The study file as the researcher wrote it, comments and layout included, which the
    dashboard shows and downloads; None: made otherwise (a clone, the demo), shown as
    generated from the columns."""
    languages: Mapped[list[Any]] = mapped_column(default=lambda: ["en", "de"])
    condition_order: Mapped[str] = mapped_column(String(16), default="random")
    """``random`` per participant, ``latin`` (balanced Latin square) or ``fixed``."""
    is_open: Mapped[bool] = mapped_column(Boolean, default=True)
    participant_cap: Mapped[int | None] = mapped_column(Integer, nullable=True)
    """The most participants who may join; None: no cap."""
    consent: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    """The consent text per language; None: the message catalog's."""
    questionnaires: Mapped[dict[str, Any]] = mapped_column(default=dict)
    """Replaced forms by name: a template's name or a whole form as data."""
    completion_code: Mapped[str | None] = mapped_column(String(64), nullable=True)
    redirect_url: Mapped[str | None] = mapped_column(Text, nullable=True)
    url_parameters: Mapped[list[Any]] = mapped_column(default=list)
    """Parameters of the study link kept with each participant beyond the recruiting
    platforms' own (Prolific's ``PROLIFIC_PID``, ..., MTurk's ``workerId``, ...)."""
    screen_out_code: Mapped[str | None] = mapped_column(String(64), nullable=True)
    """Shown to a participant who is screened out (consent refused, a failed attention check)."""
    screen_out_url: Mapped[str | None] = mapped_column(Text, nullable=True)
    """Where a screened-out participant is sent; placeholders as in ``redirect_url``."""
    pre_check: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    """The limits of the pre-session check (``CheckSpec`` without ``enabled``); None: none."""
    evaluation_episodes: Mapped[int] = mapped_column(Integer, default=100)
    """Episodes each run's learned model is evaluated for; 0: none."""
    evaluation_model: Mapped[str] = mapped_column(String(16), default="q")
    """``q`` or ``fused``: which model the evaluation plays."""
    fullscreen: Mapped[bool] = mapped_column(Boolean, default=False)
    """Whether the training page asks the participant to go fullscreen before training."""
    pause_when_hidden: Mapped[bool] = mapped_column(Boolean, default=False)
    """Whether the episode pauses while the participant's training page is hidden."""
    pilot_speed: Mapped[float] = mapped_column(default=1.0)
    """How much faster than the study's pace its pilot participants train (their step wait,
    countdown and playout delay are divided by it: ``LiveCondition.faster``); 1: at the pace."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    conditions: Mapped[list[Condition]] = relationship(
        back_populates="study", order_by="Condition.position", cascade="all, delete-orphan"
    )


class Condition(Base):
    """One way of training within a study: env, algorithm, interaction kind and the pacing."""

    __tablename__ = "condition"
    __table_args__ = (UniqueConstraint("study_id", "position"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"))
    position: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(100))
    env: Mapped[str] = mapped_column(String(200))
    """One of the thesis's four names or a gymnasium id (``"module:EnvId"``)."""
    env_kwargs: Mapped[dict[str, Any] | None] = mapped_column(nullable=True, default=None)
    """The study file's ``env_kwargs`` (``gymnasium.make`` keywords); None: none."""
    env_study: Mapped[dict[str, Any] | None] = mapped_column(nullable=True, default=None)
    """The study file's ``[conditions.env_study]`` table; None: the env's defaults."""
    oracle: Mapped[str | None] = mapped_column(String(1000), nullable=True, default=None)
    """Who teaches the condition's simulated participants (``"module:callable"``, a model file,
    one of the four env names); None: the env's own oracle."""
    oracle_actions: Mapped[list[Any] | None] = mapped_column(nullable=True, default=None)
    """The continuous action each of the oracle's actions stands for; None: its own actions."""
    algorithm: Mapped[str] = mapped_column(String(40))
    hyperparameters: Mapped[dict[str, Any]] = mapped_column(default=dict)
    """Overrides of the algorithm's defaults on the env (``agents.registry.resolve_config``)."""
    interaction: Mapped[str] = mapped_column(String(40))
    """``feedback``, ``advice``, ``both``, ``preference``, or kinds joined by "+"
    (``feedback+preference``)."""
    veto: Mapped[bool | None] = mapped_column(Boolean, nullable=True, default=None)
    """Whether the planned step may be vetoed; None: as the env says (the taxi)."""
    step_wait_ms: Mapped[int] = mapped_column(Integer)
    interaction_limit: Mapped[int | None] = mapped_column(Integer, nullable=True)
    episodes_per_run: Mapped[int] = mapped_column(Integer)
    runs: Mapped[int] = mapped_column(Integer)
    familiarization: Mapped[bool] = mapped_column(Boolean, default=True)
    resettable: Mapped[bool] = mapped_column(Boolean, default=False)
    stoppable: Mapped[bool] = mapped_column(Boolean, default=False)
    countdown_s: Mapped[float] = mapped_column(default=5.0)
    playout: Mapped[str] = mapped_column(String(16), default="adaptive")
    """``adaptive`` (the page's playout buffer) or ``off`` (frames painted as they come)."""
    playout_max_ms: Mapped[int | None] = mapped_column(Integer, nullable=True)
    """The most the playout buffer delays a frame, ms; None: one step wait."""

    study: Mapped[Study] = relationship(back_populates="conditions")


class Participant(Base):
    """One participant of one study: anonymous code, language, condition order, progress."""

    __tablename__ = "participant"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("study.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column("token", String(64), unique=True)
    """SHA-256 (hex) of the secret that identifies the participant's browser
    (``secrets.token_urlsafe(32)``), which only the browser keeps: a copy of the database opens
    no participant's session (migration 0007 hashed the tokens stored before)."""
    code: Mapped[str] = mapped_column(String(16), unique=True)
    """The anonymous ID code shown to the participant, who copies it into the forms."""
    external_id: Mapped[str | None] = mapped_column(String(200), nullable=True)
    """An id from a recruiting platform (``?pid=``), if any."""
    language: Mapped[str] = mapped_column(String(8), default="en")
    condition_order: Mapped[list[Any]] = mapped_column()
    """Condition positions in the order this participant trains them."""
    progress: Mapped[int] = mapped_column(Integer, default=0)
    """Index of the participant's current page in their flow (``server.participants.flow``)."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(nullable=True)
    frames_sent: Mapped[int] = mapped_column(Integer, default=0)
    frames_shown: Mapped[int] = mapped_column(Integer, default=0)
    frames_dropped: Mapped[int] = mapped_column(Integer, default=0)
    platform: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    """The study link's parameters from the recruiting platform (``PROLIFIC_PID``,
    ``STUDY_ID``, ``SESSION_ID``, ``workerId``, ``assignmentId``, ``hitId`` and the study's
    ``url_parameters``), as they came; None: the link had none."""
    screened_out: Mapped[str | None] = mapped_column(String(32), nullable=True)
    """Why the participant was screened out (``consent_refused``, ``attention_check``,
    ``connection``); None: they were not."""
    screened_out_at: Mapped[datetime | None] = mapped_column(nullable=True)
    pre_check: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    """The pre-session check (``server.participants.check.CheckRecord``): the limits applied,
    set when they join, and the figures measured with the outcome; None: no check page."""
    pilot: Mapped[bool] = mapped_column(Boolean, default=False)
    """A simulated participant of a pilot (``coachable pilot``): shown as such in the monitor,
    left out of the results unless asked for, exported with this column, deletable at once."""


class QuestionnaireResponse(Base):
    """The answers a participant submitted on one page of their flow."""

    __tablename__ = "questionnaire_response"
    __table_args__ = (UniqueConstraint("participant_id", "page"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True
    )
    page: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(40))
    """The questionnaire: ``consent``, ``demographics``, ``impression``, ``final``."""
    condition_id: Mapped[int | None] = mapped_column(ForeignKey("condition.id"), nullable=True)
    answers: Mapped[dict[str, Any]] = mapped_column()
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class TrainingRun(Base):
    """A familiarization or a training run of one participant in one condition."""

    __tablename__ = "training_run"
    __table_args__ = (UniqueConstraint("participant_id", "condition_id", "kind", "number"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True
    )
    condition_id: Mapped[int] = mapped_column(ForeignKey("condition.id"))
    kind: Mapped[str] = mapped_column(String(16))
    """``familiarization`` or ``training``."""
    number: Mapped[int] = mapped_column(Integer)
    """1..runs for training runs; 1 for the familiarization."""
    seed: Mapped[int] = mapped_column(Integer)
    config: Mapped[dict[str, Any]] = mapped_column()
    """The agent's complete configuration (``resolve_config``), as it was trained."""
    status: Mapped[str] = mapped_column(String(16), default="running")
    """``running``, ``completed``, ``finished_early`` (the participant ended it) or
    ``interrupted`` (its session failed; the next visit resumes it from its last checkpoint)."""
    episodes_done: Mapped[int] = mapped_column(Integer, default=0)
    started_at: Mapped[datetime] = mapped_column(default=utcnow)
    ended_at: Mapped[datetime | None] = mapped_column(nullable=True)
    frames_sent: Mapped[int] = mapped_column(Integer, default=0)
    frames_shown: Mapped[int] = mapped_column(Integer, default=0)
    frames_dropped: Mapped[int] = mapped_column(Integer, default=0)
    clock_offset: Mapped[float | None] = mapped_column(nullable=True)
    """The last estimate of browser minus server clock, seconds."""
    rtt_min: Mapped[float | None] = mapped_column(nullable=True)
    """The smallest clock-sync round trip seen, seconds."""
    clock_drift_ppm: Mapped[float | None] = mapped_column(nullable=True)

    episodes: Mapped[list[Episode]] = relationship(order_by="Episode.index")


class Episode(Base):
    """One episode of a run as the participant watched it."""

    __tablename__ = "episode"
    __table_args__ = (UniqueConstraint("run_id", "index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("training_run.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    """Order of the episode in its run, counting every episode started."""
    number: Mapped[int] = mapped_column(Integer)
    """Which of the run's episodes this is (1..n); an interrupted episode is played again."""
    seed: Mapped[int] = mapped_column(Integer)
    outcome: Mapped[str | None] = mapped_column(String(16), nullable=True)
    """``terminated``, ``truncated``, ``reset``, ``finished`` (training ended early) or
    ``interrupted`` (the server stopped); None while it runs."""
    ret: Mapped[float] = mapped_column(default=0.0)
    steps: Mapped[int] = mapped_column(Integer, default=0)
    success: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    reset: Mapped[bool] = mapped_column(Boolean, default=False)
    finished_early: Mapped[bool] = mapped_column(Boolean, default=False)
    counted: Mapped[bool] = mapped_column(Boolean, default=False)
    """True when the episode counts as one of the run's n episodes."""
    feedback: Mapped[int] = mapped_column(Integer, default=0)
    advice: Mapped[int] = mapped_column(Integer, default=0)
    vetoes: Mapped[int] = mapped_column(Integer, default=0)
    refused: Mapped[int] = mapped_column(Integer, default=0)
    pauses: Mapped[int] = mapped_column(Integer, default=0)
    """Times the page disconnected during the episode (the steps wait while it is away)."""
    rate_limited: Mapped[int] = mapped_column(Integer, default=0)
    """Events refused before they reached the episode: the page sent more than a person can
    (``ws_event_rate``); none of them is stored as an interaction."""
    frames_sent: Mapped[int] = mapped_column(Integer, default=0)
    frames_shown: Mapped[int] = mapped_column(Integer, default=0)
    frames_dropped: Mapped[int] = mapped_column(Integer, default=0)
    lateness_p50: Mapped[float | None] = mapped_column(nullable=True)
    """Median of the steps' lateness (frame sent minus deadline), ms."""
    lateness_p99: Mapped[float | None] = mapped_column(nullable=True)
    lateness_max: Mapped[float | None] = mapped_column(nullable=True)
    reanchors: Mapped[int] = mapped_column(Integer, default=0)
    """Times the pace slipped: after a pause, or a step more than one step late."""
    t_started: Mapped[float | None] = mapped_column(nullable=True)
    t_ended: Mapped[float | None] = mapped_column(nullable=True)
    hidden_s: Mapped[float] = mapped_column(default=0.0)
    """Seconds of the episode during which the training page was hidden (another tab, the
    window minimised), from its ``AttentionEvent`` rows."""
    idle_s: Mapped[float] = mapped_column(default=0.0)
    """Seconds of the episode within spans without any input longer than ``attention_idle_s``."""
    paused_s: Mapped[float] = mapped_column(default=0.0)
    """Seconds of the episode during which it was paused because the page was hidden (studies
    with ``pause_when_hidden``), from its ``pause``/``resume`` attention events."""
    attention_events: Mapped[int] = mapped_column(Integer, default=0)
    """The page's attention events during the episode (hidden, blur, fullscreen left, idle,
    and the pauses while hidden)."""


class Step(Base):
    """One step: what was shown, planned and executed, and when."""

    __tablename__ = "step"
    __table_args__ = (UniqueConstraint("episode_id", "index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    episode_id: Mapped[int] = mapped_column(ForeignKey("episode.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    observation: Mapped[list[Any]] = mapped_column()
    planned: Mapped[int] = mapped_column(Integer)
    """The action first planned in this state (advice or a veto may have changed it)."""
    executed: Mapped[int] = mapped_column(Integer)
    reward: Mapped[float] = mapped_column()
    terminated: Mapped[bool] = mapped_column(Boolean)
    truncated: Mapped[bool] = mapped_column(Boolean)
    weights: Mapped[dict[str, Any]] = mapped_column(default=dict)
    """The models' weights when the action was planned."""
    frame_seq: Mapped[int | None] = mapped_column(Integer, nullable=True)
    t_planned: Mapped[float] = mapped_column()
    t_due: Mapped[float] = mapped_column()
    """When the step's frame was due on screen by the deadline schedule."""
    t_sent: Mapped[float] = mapped_column()
    t_shown: Mapped[float | None] = mapped_column(nullable=True)
    """When the browser painted the frame, mapped to the server's clock (None: never shown)."""
    t_shown_browser: Mapped[float | None] = mapped_column(nullable=True)
    t_executed: Mapped[float] = mapped_column()


class Interaction(Base):
    """One feedback, advice or veto event, with raw and corrected times and where it went."""

    __tablename__ = "interaction"
    __table_args__ = (UniqueConstraint("run_id", "client_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("training_run.id", ondelete="CASCADE"))
    episode_id: Mapped[int] = mapped_column(ForeignKey("episode.id", ondelete="CASCADE"))
    client_id: Mapped[str] = mapped_column(String(64))
    """The browser's id of the event (a repeated id is refused as a duplicate)."""
    kind: Mapped[str] = mapped_column(String(16))
    value: Mapped[int | None] = mapped_column(Integer, nullable=True)
    action: Mapped[int | None] = mapped_column(Integer, nullable=True)
    step: Mapped[int] = mapped_column(Integer)
    """The step on screen at the key press, which the event refers to."""
    frame_seq: Mapped[int | None] = mapped_column(Integer, nullable=True)
    """The frame the browser says was on screen at the key press."""
    t_browser: Mapped[float] = mapped_column()
    t_server: Mapped[float] = mapped_column()
    """The key press on the server's clock (latency-corrected)."""
    t_received: Mapped[float] = mapped_column()
    clock_offset: Mapped[float | None] = mapped_column(nullable=True)
    """The offset (browser minus server, seconds) used to map the time."""
    accepted: Mapped[bool] = mapped_column(Boolean)
    reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    credited: Mapped[list[Any]] = mapped_column(default=list)
    """[step, weight] pairs the feedback was credited to."""
    planned_after: Mapped[int | None] = mapped_column(Integer, nullable=True)


class PreferenceQuery(Base):
    """A preference query: the two clips shown, and the answer with its raw and corrected times."""

    __tablename__ = "preference_query"
    __table_args__ = (UniqueConstraint("run_id", "query"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("training_run.id", ondelete="CASCADE"))
    episode_id: Mapped[int | None] = mapped_column(
        ForeignKey("episode.id", ondelete="CASCADE"), nullable=True
    )
    """The episode after which the query was asked."""
    query: Mapped[int] = mapped_column(Integer)
    """The query's id within the run (the ``query`` message's ``id``)."""
    left_episode: Mapped[int] = mapped_column(Integer)
    """The left clip's episode (the run's episode index, from 0), first and last step."""
    left_first: Mapped[int] = mapped_column(Integer)
    left_last: Mapped[int] = mapped_column(Integer)
    right_episode: Mapped[int] = mapped_column(Integer)
    right_first: Mapped[int] = mapped_column(Integer)
    right_last: Mapped[int] = mapped_column(Integer)
    left_frames: Mapped[list[Any]] = mapped_column(default=list)
    """The frame sequence numbers the page plays the left clip from."""
    right_frames: Mapped[list[Any]] = mapped_column(default=list)
    t_asked: Mapped[float] = mapped_column()
    """When the query was sent, server clock."""
    answer: Mapped[str | None] = mapped_column(String(16), nullable=True)
    """``left``, ``right``, ``equal``, ``cant_tell``; None: not answered."""
    client_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    answer_episode_id: Mapped[int | None] = mapped_column(
        ForeignKey("episode.id", ondelete="SET NULL"), nullable=True
    )
    """The episode running when the answer arrived."""
    t_browser: Mapped[float | None] = mapped_column(nullable=True)
    t_server: Mapped[float | None] = mapped_column(nullable=True)
    """The answer on the server's clock (latency-corrected)."""
    t_received: Mapped[float | None] = mapped_column(nullable=True)
    clock_offset: Mapped[float | None] = mapped_column(nullable=True)
    response_s: Mapped[float | None] = mapped_column(nullable=True)
    """Seconds from the query reaching the page to the answer (both on the server's clock)."""


class AttentionEvent(Base):
    """The training page hidden or shown, losing or regaining focus, leaving or entering
    fullscreen, or idle without input: what the page reported, when, and on whose clock."""

    __tablename__ = "attention_event"

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), index=True
    )
    episode_id: Mapped[int | None] = mapped_column(
        ForeignKey("episode.id", ondelete="CASCADE"), nullable=True
    )
    """The episode running at the event's corrected time; None: between episodes."""
    kind: Mapped[str] = mapped_column(String(24))
    """``hidden``, ``visible``, ``blur``, ``focus``, ``fullscreen_exit``, ``fullscreen_enter``,
    ``idle_start`` (the last input, once the idle limit has passed), ``idle_end``; and, stored
    by the live session of a study with ``pause_when_hidden``, ``pause`` and ``resume``: when
    its episodes stopped for a hidden page and went on (at the server's receive time)."""
    t_browser: Mapped[float] = mapped_column()
    t_server: Mapped[float] = mapped_column()
    """The event on the server's clock: the browser time mapped with the run's clock offset,
    the receive time where none is known yet."""
    t_received: Mapped[float] = mapped_column()
    clock_offset: Mapped[float | None] = mapped_column(nullable=True)
    """Browser minus server clock used for ``t_server``, seconds (None: none known)."""


class Checkpoint(Base):
    """The agent's complete learning state after an episode or at the end of a run."""

    __tablename__ = "checkpoint"

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(
        ForeignKey("training_run.id", ondelete="CASCADE"), index=True
    )
    kind: Mapped[str] = mapped_column(String(8))
    """``episode`` or ``run``."""
    episodes_done: Mapped[int] = mapped_column(Integer)
    episode_index: Mapped[int] = mapped_column(Integer)
    """Episodes started in the run so far (the next episode's ``index``)."""
    agent: Mapped[bytes] = mapped_column(LargeBinary)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class AdminAccount(Base):
    """A researcher who may use the dashboard; the password is kept as an argon2 hash."""

    __tablename__ = "admin_account"

    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    password_hash: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class AdminSession(Base):
    """A logged-in dashboard session: the SHA-256 of its cookie, its CSRF token, its expiry."""

    __tablename__ = "admin_session"

    id: Mapped[int] = mapped_column(primary_key=True)
    admin_id: Mapped[int] = mapped_column(
        ForeignKey("admin_account.id", ondelete="CASCADE"), index=True
    )
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    expires_at: Mapped[float] = mapped_column()
    """Seconds on the server's clock after which the cookie is refused."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class LoginAttempt(Base):
    """A dashboard login being checked, or failed, within the limit's window.

    Counted per client address and per account name, before the password is hashed, by every
    server process on the database; a successful login deletes its own row only.
    """

    __tablename__ = "login_attempt"

    id: Mapped[int] = mapped_column(primary_key=True)
    address: Mapped[str] = mapped_column(String(64), index=True)
    account: Mapped[str] = mapped_column(String(64), index=True)
    """SHA-256 of the name typed, normalised: a password typed as the name is not kept."""
    t: Mapped[float] = mapped_column(index=True)
    """Seconds on the server's clock when the attempt began."""


class Evaluation(Base):
    """The learned model of one training run played without interaction for N episodes."""

    __tablename__ = "evaluation"

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(
        ForeignKey("training_run.id", ondelete="CASCADE"), index=True
    )
    model: Mapped[str] = mapped_column(String(16), default="q")
    """``q`` (the reward model alone, as in thesis 5.3.3) or ``fused`` (the training policy)."""
    episodes: Mapped[int] = mapped_column(Integer)
    """Episodes to play."""
    status: Mapped[str] = mapped_column(String(16), default="pending")
    """``pending``, ``running``, ``done`` or ``failed``."""
    returns: Mapped[list[Any]] = mapped_column(default=list)
    """Episodic returns played so far, in order."""
    successes: Mapped[list[Any]] = mapped_column(default=list)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(nullable=True)


class LiveProcess(Base):
    """A server process on this database, while it runs: who it is, where the others reach it,
    and its last heartbeat (one older than a few seconds: the process was killed or hangs)."""

    __tablename__ = "live_process"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    """Random, made when the process starts."""
    host: Mapped[str] = mapped_column(String(255))
    pid: Mapped[int] = mapped_column(Integer)
    address: Mapped[str] = mapped_column(String(255))
    """The URL the other processes open its live views on (``internal_url``)."""
    started: Mapped[float] = mapped_column()
    """Seconds on the server's clock when the process started."""
    heartbeat: Mapped[float] = mapped_column(index=True)
    """Seconds on the server's clock of its last heartbeat."""


class LivePresence(Base):
    """A live session a server process holds, with the monitor's figures of its last heartbeat."""

    __tablename__ = "live_presence"

    process_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("live_process.id", ondelete="CASCADE"), primary_key=True
    )
    participant_id: Mapped[int] = mapped_column(Integer, primary_key=True, index=True)
    """The participant (no foreign key: a withdrawal is refused while this row is fresh, and a
    killed process's rows must not hold a withdrawal up once stale)."""
    figures: Mapped[dict[str, Any]] = mapped_column()
    """What the monitor shows of the session (``server.admin.monitor.session_figures``)."""
    updated: Mapped[float] = mapped_column()
    """Seconds on the server's clock when the figures were taken."""


class CheckClaim(Base):
    """A pre-session check being measured now, by whichever server process holds its socket:
    one check of a participant at a time, across every process on the database."""

    __tablename__ = "check_claim"

    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participant.id", ondelete="CASCADE"), primary_key=True
    )
    holder: Mapped[str] = mapped_column(String(32))
    """The check's own random id (its socket's), which alone may release the claim."""
    expires: Mapped[float] = mapped_column()
    """Server seconds after which the claim lapses (a process killed mid-check holds it no
    longer than a check can last)."""
