"""A study's training runs read from the database into plain records for the statistics."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import func, select, true
from sqlalchemy.orm import Session

from envs import study_info
from server.db.models import (
    Condition,
    Episode,
    Evaluation,
    Interaction,
    Participant,
    QuestionnaireResponse,
    Study,
    TrainingRun,
)
from server.studies.service import condition_env


@dataclass
class RunRecord:
    """One training run: its episodes' returns and interactions, duration and evaluation."""

    run_id: int
    participant_id: int
    participant: str
    """The participant's anonymous code."""
    condition: int
    """The condition's position in the study."""
    number: int
    """The try: 1..runs."""
    status: str
    returns: list[float] = field(default_factory=list)
    """Returns of the counted episodes, by episode number."""
    interactions: list[Counter[str]] = field(default_factory=list)
    """Per counted episode: accepted interactions by label (good, bad, advice:<action>, veto)."""
    duration_s: float | None = None
    evaluation: list[float] | None = None
    """The returns of the finished evaluation of the learned model, if there is one."""
    evaluation_success: list[bool | None] | None = None
    """Per evaluation episode: success, None for an env that does not tell."""
    evaluation_pending: bool = False
    evaluation_status: str | None = None
    """The status of the run's latest evaluation; None: never queued."""
    evaluation_model: str | None = None
    """The model the evaluation plays: ``q`` or ``fused``."""

    @property
    def finished_early(self) -> bool:
        """The participant ended the run before its last episode."""
        return self.status == "finished_early"

    def interactions_per_episode(self) -> list[int]:
        """All accepted interactions per counted episode."""
        return [sum(c.values()) for c in self.interactions]


def interaction_label(kind: str, value: int | None, action: int | None, actions: list[str]) -> str:
    """How the results name an interaction: good/bad feedback, advice per action, veto."""
    if kind == "feedback":
        return "good" if (value or 0) > 0 else "bad"
    if kind == "advice":
        name = actions[action] if action is not None and 0 <= action < len(actions) else action
        return f"advice:{name}"
    return kind


def study_by_slug(session: Session, slug: str) -> Study | None:
    """The study with link ``slug``."""
    return session.scalar(select(Study).where(Study.slug == slug))


def load_runs(session: Session, study: Study, pilots: bool = False) -> list[RunRecord]:
    """Every training run of the study's participants (familiarizations left out); the pilot
    participants' only when ``pilots`` says so."""
    conditions = {
        c.id: c for c in session.scalars(select(Condition).where(Condition.study_id == study.id))
    }
    actions = {
        cid: [a.name for a in study_info(condition_env(c)).actions] for cid, c in conditions.items()
    }
    query = (
        select(TrainingRun, Participant.code)
        .join(Participant, Participant.id == TrainingRun.participant_id)
        .where(Participant.study_id == study.id, TrainingRun.kind == "training")
        .where(pilots_kept(pilots))
        .order_by(TrainingRun.participant_id, TrainingRun.condition_id, TrainingRun.number)
    )
    records: list[RunRecord] = []
    for run, code in session.execute(query):
        condition = conditions[run.condition_id]
        record = RunRecord(
            run.id, run.participant_id, code, condition.position, run.number, run.status
        )
        if run.ended_at is not None:
            record.duration_s = (run.ended_at - run.started_at).total_seconds()
        episodes = session.scalars(
            select(Episode).where(Episode.run_id == run.id, Episode.counted).order_by(Episode.index)
        ).all()
        # An interrupted episode is played again under its number: the last one counts.
        by_number = {e.number: e for e in episodes}
        ordered = [by_number[k] for k in sorted(by_number)]
        slot = {e.id: i for i, e in enumerate(ordered)}
        record.returns = [e.ret for e in ordered]
        record.interactions = [Counter() for _ in ordered]
        rows = session.execute(
            select(
                Interaction.episode_id, Interaction.kind, Interaction.value, Interaction.action
            ).where(Interaction.run_id == run.id, Interaction.accepted)
        )
        for episode_id, kind, value, action in rows:
            if episode_id in slot:
                label = interaction_label(kind, value, action, actions[run.condition_id])
                record.interactions[slot[episode_id]][label] += 1
        evaluation = session.scalar(
            select(Evaluation).where(Evaluation.run_id == run.id).order_by(Evaluation.id.desc())
        )
        if evaluation is not None:
            record.evaluation_status = evaluation.status
            record.evaluation_model = evaluation.model
        if evaluation is not None and evaluation.status == "done" and evaluation.returns:
            record.evaluation = [float(r) for r in evaluation.returns]
            record.evaluation_success = [
                None if s is None else bool(s) for s in evaluation.successes
            ]
        elif evaluation is not None and evaluation.status in ("pending", "running"):
            record.evaluation_pending = True
        records.append(record)
    return records


def pilots_kept(pilots: bool) -> Any:
    """The condition on ``Participant`` rows: every participant, or the real ones alone."""
    return true() if pilots else Participant.pilot.is_(False)


def pilot_count(session: Session, study: Study) -> int:
    """How many of the study's participants are pilots (``coachable pilot``)."""
    query = select(func.count(Participant.id)).where(
        Participant.study_id == study.id, Participant.pilot
    )
    return int(session.scalar(query) or 0)


def attention_by_participant(
    session: Session, study: Study, pilots: bool = False
) -> list[dict[str, Any]]:
    """Per participant with episodes: seconds hidden, idle and paused (``pause_when_hidden``)
    and attention events over all their episodes (familiarizations too: the page was watched
    then as well)."""
    query = (
        select(
            Participant.code,
            func.count(Episode.id),
            func.coalesce(func.sum(Episode.hidden_s), 0.0),
            func.coalesce(func.sum(Episode.idle_s), 0.0),
            func.coalesce(func.sum(Episode.paused_s), 0.0),
            func.coalesce(func.sum(Episode.attention_events), 0),
        )
        .join(TrainingRun, TrainingRun.participant_id == Participant.id)
        .join(Episode, Episode.run_id == TrainingRun.id)
        .where(Participant.study_id == study.id, pilots_kept(pilots))
        .group_by(Participant.id, Participant.code)
        .order_by(Participant.id)
    )
    return [
        {
            "participant": code,
            "episodes": int(n),
            "hidden_s": float(hidden),
            "idle_s": float(idle),
            "paused_s": float(paused),
            "events": int(events),
        }
        for code, n, hidden, idle, paused, events in session.execute(query)
    ]


def load_answers(
    session: Session, study: Study, pilots: bool = False
) -> list[tuple[str, int | None, dict[str, Any]]]:
    """Every questionnaire response of the study: (name, condition position, answers); the
    pilot participants' only when ``pilots`` says so."""
    positions = {
        c.id: c.position
        for c in session.scalars(select(Condition).where(Condition.study_id == study.id))
    }
    query = (
        select(QuestionnaireResponse)
        .join(Participant, Participant.id == QuestionnaireResponse.participant_id)
        .where(Participant.study_id == study.id, pilots_kept(pilots))
        .order_by(QuestionnaireResponse.id)
    )
    return [
        (r.name, positions.get(r.condition_id) if r.condition_id else None, r.answers)
        for r in session.scalars(query)
    ]
