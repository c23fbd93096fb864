"""A study's results per condition, as in the thesis's figures and tables (5.3)."""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import asdict
from itertools import combinations
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from server.analysis.data import (
    RunRecord,
    attention_by_participant,
    load_answers,
    load_runs,
    pilot_count,
    study_by_slug,
)
from server.analysis.stats import (
    confidence_band,
    fill_finished_early,
    first_last_sums,
    paired_wilcoxon,
)
from server.db.models import Condition, Study
from server.evaluation.queue import study_progress


def curve_returns(record: RunRecord, episodes: int) -> list[float] | None:
    """The run's returns for the learning curve, or None when the run is left out.

    A run with all its episodes is used as it is; a shorter one is filled with the mean of its
    evaluation (thesis 5.3.2) and left out when it has no finished evaluation.
    """
    if len(record.returns) >= episodes:
        return record.returns[:episodes]
    if record.evaluation:
        return fill_finished_early(record.returns, episodes, float(np.mean(record.evaluation)))
    return None


def mean_or_none(values: list[float]) -> float | None:
    """The mean, None for no values."""
    return float(np.mean(values)) if values else None


def interaction_means(records: list[RunRecord]) -> dict[str, list[float]]:
    """Average interactions per episode by label, over the runs that reached the episode."""
    labels = sorted({label for r in records for c in r.interactions for label in c})
    width = max((len(r.interactions) for r in records), default=0)
    means: dict[str, list[float]] = {}
    for label in labels:
        means[label] = [
            float(np.mean([r.interactions[j][label] for r in records if len(r.interactions) > j]))
            for j in range(width)
        ]
    return means


def condition_results(
    condition: Condition, records: list[RunRecord], level: float
) -> dict[str, Any]:
    """Curve, interactions, duration and evaluation of one condition."""
    episodes = condition.episodes_per_run
    curves = {r.run_id: curve_returns(r, episodes) for r in records}
    used = [c for c in curves.values() if c is not None]
    evaluated = [r for r in records if r.evaluation]
    durations = [r.duration_s for r in records if r.duration_s is not None]
    return {
        "position": condition.position,
        "name": condition.name,
        "algorithm": condition.algorithm,
        "interaction": condition.interaction,
        "episodes_per_run": episodes,
        "runs": len(records),
        "runs_finished_early": sum(r.finished_early for r in records),
        "runs_in_curve": len(used),
        "runs_filled": sum(1 for r in records if curves[r.run_id] and len(r.returns) < episodes),
        "runs_left_out": [r.run_id for r in records if curves[r.run_id] is None],
        "curve": asdict(confidence_band(used, level)),
        # The mean over every counted episode of every run, not a run's sum (``METRICS``).
        "mean_training_return": mean_or_none([x for r in records for x in r.returns]),
        "interactions_per_episode": interaction_means(records),
        "mean_interactions_per_episode": mean_or_none(
            [x for r in records for x in r.interactions_per_episode()]
        ),
        "mean_duration_s": mean_or_none(durations),
        "evaluation": {
            "runs": len(evaluated),
            "pending": sum(r.evaluation_pending for r in records),
            "failed": sum(r.evaluation_status == "failed" for r in records),
            "models": sorted({r.evaluation_model for r in records if r.evaluation_model}),
            "mean_return": mean_or_none([x for r in evaluated for x in r.evaluation or []]),
            "success_rate": mean_or_none(
                [float(s) for r in evaluated for s in r.evaluation_success or [] if s is not None]
            ),
            "returns": [r.evaluation for r in evaluated],
        },
    }


METRICS: dict[str, str] = {
    "training_return": "return per run (sum over its episodes)",
    "interactions": "interactions per run (sum over its episodes)",
    "evaluation_return": "evaluation return per run (mean over its evaluation episodes)",
}
"""What each measure of the tests between conditions is, as the results page names it: one
number per run (its sum; the evaluation's mean), unlike the conditions' means per episode
(``mean_training_return``, ``mean_interactions_per_episode``)."""


def test_dict(test: Any, alpha: float) -> dict[str, Any]:
    """A paired test as the API shows it."""
    return {**asdict(test), "significant": test.significant(alpha)}


def between_conditions(
    conditions: list[Condition], records: list[RunRecord], alpha: float
) -> list[dict[str, Any]]:
    """Wilcoxon tests per pair of conditions, runs paired by participant and try (5.3.1).

    Training return: the run's cumulative reward over the curve's episodes (filled as there);
    interactions: every accepted interaction of the run; evaluation return: the mean return of
    the run's learned model in its evaluation (pairs where both runs were evaluated).
    """
    by_key = {(r.participant_id, r.number, r.condition): r for r in records}
    tests = []
    for a, b in combinations(conditions, 2):
        pairs = [
            (r, by_key[(r.participant_id, r.number, b.position)])
            for r in records
            if r.condition == a.position and (r.participant_id, r.number, b.position) in by_key
        ]
        returns = [
            (sum(x), sum(y))
            for ra, rb in pairs
            if (x := curve_returns(ra, a.episodes_per_run)) is not None
            and (y := curve_returns(rb, b.episodes_per_run)) is not None
        ]
        interactions = [
            (sum(ra.interactions_per_episode()), sum(rb.interactions_per_episode()))
            for ra, rb in pairs
        ]
        evaluations = [
            (float(np.mean(ra.evaluation)), float(np.mean(rb.evaluation)))
            for ra, rb in pairs
            if ra.evaluation and rb.evaluation
        ]
        for metric, values in (
            ("training_return", returns),
            ("interactions", interactions),
            ("evaluation_return", evaluations),
        ):
            test = paired_wilcoxon([float(x) for x, _ in values], [float(y) for _, y in values])
            tests.append(
                {
                    "a": a.name,
                    "b": b.name,
                    "metric": metric,
                    "label": METRICS[metric],
                    **test_dict(test, alpha),
                }
            )
    return tests


def first_vs_last(
    conditions: list[Condition], records: list[RunRecord], alpha: float
) -> list[dict[str, Any]]:
    """Per condition: interactions of the first two against the last two episodes (5.3.2)."""
    tests = []
    for condition in conditions:
        sums = [
            s
            for r in records
            if r.condition == condition.position
            and (s := first_last_sums(r.interactions_per_episode())) is not None
        ]
        test = paired_wilcoxon([x for x, _ in sums], [y for _, y in sums])
        tests.append({"condition": condition.name, **test_dict(test, alpha)})
    return tests


def questionnaire_summary(
    answers: list[tuple[str, int | None, dict[str, Any]]], names: dict[int, str]
) -> list[dict[str, Any]]:
    """Per questionnaire (and condition) and question: how often each answer was given."""
    grouped: dict[tuple[str, str | None], dict[str, Counter[str]]] = defaultdict(
        lambda: defaultdict(Counter)
    )
    for name, position, given in answers:
        condition = names.get(position) if position is not None else None
        for question, value in given.items():
            values = value if isinstance(value, list) else [value]
            for v in values:
                grouped[(name, condition)][question][str(v)] += 1
    return [
        {
            "questionnaire": name,
            "condition": condition,
            "questions": {q: dict(c.most_common()) for q, c in questions.items()},
        }
        for (name, condition), questions in grouped.items()
    ]


def study_results(
    session: Session, study: Study, level: float, alpha: float, pilots: bool = False
) -> dict[str, Any]:
    """Everything the results page shows for ``study``: of its real participants, or with
    ``pilots`` of its pilot participants too (which is what a pilot is for: the same page)."""
    conditions = list(study.conditions)
    records = load_runs(session, study, pilots)
    per_condition = [
        condition_results(c, [r for r in records if r.condition == c.position], level)
        for c in conditions
    ]
    return {
        "study": study.slug,
        "name": study.name,
        "confidence_level": level,
        "significance_level": alpha,
        "participants": len({r.participant_id for r in records}),
        "pilots": {"shown": pilots, "count": pilot_count(session, study)},
        "evaluation_settings": {
            "episodes": study.evaluation_episodes,
            "model": study.evaluation_model,
        },
        "evaluations": study_progress(session, study.id),
        "conditions": per_condition,
        "between_conditions": between_conditions(conditions, records, alpha),
        "first_vs_last": first_vs_last(conditions, records, alpha),
        "attention": attention_by_participant(session, study, pilots),
        "questionnaires": questionnaire_summary(
            load_answers(session, study, pilots), {c.position: c.name for c in conditions}
        ),
    }


def results_for_slug(
    session: Session, slug: str, level: float, alpha: float, pilots: bool = False
) -> dict[str, Any] | None:
    """``study_results`` of the study with link ``slug``; None if there is none."""
    study = study_by_slug(session, slug)
    return None if study is None else study_results(session, study, level, alpha, pilots)
