"""The pre-session check: the figures it measures, how they are reckoned, and the decision.

A study whose file has ``[check] enabled = true`` puts a check page after the consent: before
anything else is asked of them, the participant's connection and display are measured against
the study's limits (``server.studies.spec.CheckSpec``) over ``/ws/check``
(``server.participants.check_socket``):

- **Round trip and jitter.** The server pings the page every 100 ms for one second and then
  while the frames stream; the page answers each at once with its clock. The round trips are
  the server's own measurement (``rtt_p50_ms``, ``rtt_p95_ms``); the jitter is the mean
  difference between consecutive round trips (RFC 3550's, unsmoothed).
- **Clock offset.** From the quickest round trip, by the NTP midpoint formula
  (``server.live.clock.ClockSync``): the page read its clock halfway through the round trip.
- **Frames.** ``seconds`` of frames of the study's first condition, sent at its step wait; the
  page paints each at the next display refresh and reports the ``requestAnimationFrame`` time.
  The server maps each paint onto its own clock with the offset and takes its lateness behind
  the frame's due time. The smallest lateness is the connection's steady delay, which the
  training page's playout buffer absorbs; a frame painted more than one step wait later than
  that, or never painted, is *late* (the participant would see the pace stutter).
- **Refresh rate.** Only the page can see it: the median interval of its animation frames.

The participant passes when every figure is within its limit; one outside it screens them out
(``screen_out_unfit``, with the study's screen-out code or redirect). The limits applied are
stored with the participant when they join and the figures with the outcome when the check
ends (``Participant.pre_check``, a ``CheckRecord``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from server.db.models import Participant, Study
from server.participants.recruiting import screen_out

PING_INTERVAL_S = 0.1
"""Seconds between the server's pings, for the whole check."""
PING_LEAD_S = 1.0
"""Seconds of pings alone before the first frame."""
PAINT_GRACE_S = 0.5
"""Seconds after the last frame's due time before the page is asked for its report."""
LIMITS = ("rtt", "jitter", "refresh", "frames")
"""The figures a check may fail on, in the order the page names them."""


@dataclass(frozen=True)
class CheckLimits:
    """What a study asks of a participant's connection and display (``CheckSpec``)."""

    seconds: float = 3.0
    max_rtt_ms: float = 300.0
    max_jitter_ms: float = 50.0
    min_refresh_hz: float = 50.0
    max_late_frames_percent: float = 10.0

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CheckLimits:
        """The limits as ``to_json`` (or a ``CheckSpec`` dump) wrote them."""
        return cls(**{k: float(data[k]) for k in cls.__dataclass_fields__ if k in data})

    def to_json(self) -> dict[str, float]:
        """The limits as stored."""
        return asdict(self)


def study_limits(study: Study) -> CheckLimits | None:
    """The study's check limits; None: the study has no check."""
    return None if study.pre_check is None else CheckLimits.from_json(study.pre_check)


@dataclass(frozen=True)
class CheckFigures:
    """What one check measured; times in ms, None where nothing could be measured."""

    rtt_p50_ms: float | None
    rtt_p95_ms: float | None
    jitter_ms: float | None
    clock_offset_ms: float | None
    """The page's clock minus the server's."""
    refresh_hz: float | None
    """As the page measured it."""
    frames_due: int
    frames_painted: int
    frames_late: int
    """Frames painted late (beyond the steady delay by more than a step wait)."""
    late_percent: float
    """Frames painted late or not at all, in percent of those due."""
    pings: int
    pongs: int
    step_wait_ms: int
    page_rtt_p50_ms: float | None = None
    """The page's own round trips to the server, as it reported them (kept, not decided on)."""
    page_clock_offset_ms: float | None = None

    def failed(self, limits: CheckLimits) -> tuple[str, ...]:
        """The limits these figures are outside of (``LIMITS``); empty: passed."""
        outside = {
            "rtt": self.rtt_p50_ms is None or self.rtt_p50_ms > limits.max_rtt_ms,
            "jitter": self.jitter_ms is None or self.jitter_ms > limits.max_jitter_ms,
            "refresh": self.refresh_hz is None or self.refresh_hz < limits.min_refresh_hz,
            "frames": self.late_percent > limits.max_late_frames_percent,
        }
        return tuple(name for name in LIMITS if outside[name])


@dataclass(frozen=True)
class CheckRecord:
    """A participant's check as stored: the limits applied and, once measured, the outcome."""

    limits: CheckLimits
    figures: CheckFigures | None = None
    failed: tuple[str, ...] = field(default=())
    t_measured: float | None = None
    """When the outcome was decided, server clock (Unix seconds)."""

    @property
    def state(self) -> str:
        """``due`` (not yet measured), ``passed`` or ``failed``."""
        if self.figures is None:
            return "due"
        return "failed" if self.failed else "passed"

    def to_json(self) -> dict[str, Any]:
        """The record as ``Participant.pre_check`` holds it."""
        return {
            "limits": self.limits.to_json(),
            "state": self.state,
            "figures": None if self.figures is None else asdict(self.figures),
            "failed": list(self.failed),
            "t_measured": self.t_measured,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> CheckRecord:
        """The record ``to_json`` wrote."""
        figures = data.get("figures")
        return cls(
            limits=CheckLimits.from_json(data.get("limits") or {}),
            figures=None if figures is None else CheckFigures(**figures),
            failed=tuple(data.get("failed") or ()),
            t_measured=data.get("t_measured"),
        )


def check_at_join(study: Study) -> dict[str, Any] | None:
    """What a new participant of ``study`` starts with: the limits, due; None: no check."""
    limits = study_limits(study)
    return None if limits is None else CheckRecord(limits).to_json()


def participant_check(participant: Participant) -> CheckRecord | None:
    """The participant's check; None: their flow has none."""
    data = participant.pre_check
    return None if data is None else CheckRecord.from_json(data)


def screen_out_unfit(participant: Participant) -> None:
    """The one place a failed check screens the participant out (the recruiting platforms'
    screen-out page, code and redirect, ``server.participants.recruiting``)."""
    screen_out(participant, "connection")


# -- the arithmetic ----------------------------------------------------------------------------


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0–100) of ``values``, linearly interpolated (numpy's default)."""
    ordered = sorted(values)
    if not ordered:
        raise ValueError("no values")
    rank = (len(ordered) - 1) * q / 100.0
    low = math.floor(rank)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (rank - low)


def jitter(rtts: Sequence[float]) -> float | None:
    """The mean absolute difference between consecutive round trips; None: fewer than two."""
    if len(rtts) < 2:
        return None
    return sum(abs(b - a) for a, b in zip(rtts, rtts[1:], strict=False)) / (len(rtts) - 1)


@dataclass(frozen=True)
class SentFrame:
    """A frame of the check as the server sent it (server seconds)."""

    seq: int
    due: float
    sent: float


@dataclass(frozen=True)
class Paint:
    """A paint the page reported: its time on the page's clock and when the report arrived."""

    t_browser: float
    received: float


def late_frames(
    frames: Sequence[SentFrame],
    paints: Mapping[int, Paint],
    offset: float | None,
    step_wait: float,
    tolerance: float,
) -> tuple[int, int]:
    """(frames painted, frames painted late) of ``frames``, in seconds throughout.

    Each paint is mapped onto the server's clock with ``offset`` (page minus server); a paint
    that would lie before its frame was sent or after its report arrived, by more than
    ``tolerance`` (the offset's error), is impossible and counts as not painted. Lateness is
    the mapped paint time minus the due time; the smallest is the steady delay, and a frame
    more than ``step_wait`` behind it is late.
    """
    if offset is None:
        return 0, 0
    lateness = []
    for frame in frames:
        paint = paints.get(frame.seq)
        if paint is None:
            continue
        t_server = paint.t_browser - offset
        if frame.sent - tolerance <= t_server <= paint.received + tolerance:
            lateness.append(t_server - frame.due)
    if not lateness:
        return 0, 0
    steady = min(lateness)
    return len(lateness), sum(1 for x in lateness if x - steady > step_wait)


def figures_of(
    rtts: Sequence[float],
    pings: int,
    offset: float | None,
    frames: Sequence[SentFrame],
    paints: Mapping[int, Paint],
    step_wait_ms: int,
    report: Mapping[str, float | None],
    tolerance: float,
) -> CheckFigures:
    """The check's figures from the server's round trips (s, in order), its clock offset (s),
    the frames it sent, the paints reported and the page's report."""
    painted, late = late_frames(frames, paints, offset, step_wait_ms / 1000.0, tolerance)
    due = len(frames)
    missing = due - painted
    ms = [r * 1000.0 for r in rtts]
    spread = jitter(ms)
    return CheckFigures(
        rtt_p50_ms=round(percentile(ms, 50), 2) if ms else None,
        rtt_p95_ms=round(percentile(ms, 95), 2) if ms else None,
        jitter_ms=None if spread is None else round(spread, 2),
        clock_offset_ms=None if offset is None else round(offset * 1000.0, 2),
        refresh_hz=report.get("refresh_hz"),
        frames_due=due,
        frames_painted=painted,
        frames_late=late,
        late_percent=round(100.0 * (late + missing) / due, 2) if due else 0.0,
        pings=pings,
        pongs=len(rtts),
        step_wait_ms=step_wait_ms,
        page_rtt_p50_ms=report.get("rtt_ms"),
        page_clock_offset_ms=report.get("offset_ms"),
    )


# -- the record's other readers ------------------------------------------------------------------


CHECK_COLUMNS = [
    "participant_id",
    "state",
    "passed",
    "failed",
    "t_measured_unix",
    *CheckFigures.__dataclass_fields__,
    *(f"limit_{name}" for name in CheckLimits.__dataclass_fields__),
]
"""The export's ``pre_session_checks`` table (its one time in Unix seconds, ``_unix``, as
every time of the export)."""


def check_rows(participants: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per exported participant whose flow has the check (the tidy form of
    ``Participant.pre_check``)."""
    table = []
    for p in participants:
        if p.get("pre_check") is None:
            continue
        record = CheckRecord.from_json(p["pre_check"])
        figures = asdict(record.figures) if record.figures else {}
        row: dict[str, Any] = {
            "participant_id": p["id"],
            "state": record.state,
            "passed": None if record.figures is None else not record.failed,
            "failed": " ".join(record.failed),
            "t_measured_unix": record.t_measured,
        }
        row.update({name: figures.get(name) for name in CheckFigures.__dataclass_fields__})
        row.update({f"limit_{k}": v for k, v in record.limits.to_json().items()})
        table.append(row)
    return table
