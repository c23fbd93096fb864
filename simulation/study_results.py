"""Running a simulated user study into a directory, and what it reports.

The output is the simulator's (``episodes.csv``, ``evaluation.csv``, ``summary.json``, figures;
the CSVs with the participant and the condition's position in their session in front) and
``study.json``: per condition the thesis's measures with the mean and a 95 % interval over runs
beside the thesis's number, the participants as drawn, and the Wilcoxon signed-rank tests the
thesis ran with their statistic and p-value beside the thesis's. Runs are stored as the
simulator stores them (``runs/``), so an interrupted study resumes.

The measures of one run: ``train_return`` the mean training return per episode, ``run_return``
its sum over the run (5.3.1's "cumulative reward for the 7 training episodes"),
``train_success`` the successful training episodes, ``eval_return`` and ``eval_success`` the
evaluation's mean return and success rate, ``interactions`` the accepted interactions per
episode.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from simulation.results import EVALUATION_COLUMNS, Z95, episode_columns, summarize, write_rows
from simulation.runner import RunResult
from simulation.user_study import (
    ParticipantJob,
    StudyTest,
    UserStudy,
    participant_of,
    run_session,
    session_order,
    session_plan,
)

COUNT_PREFIXES = ("feedback_", "advice_", "veto")


def interactions(row: dict[str, Any]) -> int:
    """Accepted interactions of one episode row."""
    return sum(v for k, v in row.items() if k.startswith(COUNT_PREFIXES))


def run_measures(result: RunResult) -> dict[str, float | None]:
    """The study's measures of one run."""
    returns = [row["return"] for row in result.episodes]
    evaluation = result.evaluation
    successes = [row["success"] for row in evaluation if row["success"] is not None]
    trained = [row["success"] for row in result.episodes if row["success"] is not None]
    return {
        "train_return": float(np.mean(returns)),
        "run_return": float(np.sum(returns)),
        "train_success": float(sum(trained)) if trained else None,
        "eval_return": float(np.mean([r["return"] for r in evaluation])) if evaluation else None,
        "eval_success": float(np.mean(successes)) if successes else None,
        "interactions": float(np.mean([interactions(row) for row in result.episodes])),
    }


def mean_interval(values: Sequence[float]) -> dict[str, Any]:
    """Mean, the Gaussian 95 % interval over the values (None for fewer than two), and n.

    The interval is clipped to the range of the values, as the learning curves' band is
    (simulation.plots): with five runs the Gaussian interval of a success rate reaches below 0.
    """
    x = np.asarray(values, dtype=np.float64)
    mean = float(x.mean())
    if x.size < 2:
        return {"mean": mean, "ci95": None, "n": int(x.size)}
    half = Z95 * float(x.std(ddof=1)) / math.sqrt(x.size)
    low, high = max(mean - half, float(x.min())), min(mean + half, float(x.max()))
    return {"mean": mean, "ci95": [low, high], "n": int(x.size)}


def by_condition(results: Sequence[RunResult]) -> dict[str, dict[int, RunResult]]:
    """Results per condition label and run number."""
    grouped: dict[str, dict[int, RunResult]] = {}
    for result in results:
        grouped.setdefault(result.algorithm, {})[result.run] = result
    return grouped


def wilcoxon(x: Sequence[float], y: Sequence[float]) -> dict[str, Any]:
    """The two-sided Wilcoxon signed-rank test of paired ``x`` and ``y``, as the thesis ran it."""
    from scipy.stats import wilcoxon as signed_rank

    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    differences = x - y
    result: dict[str, Any] = {
        "n": int(x.size),
        "mean_a": float(x.mean()),
        "mean_b": float(y.mean()),
        "median_difference": float(np.median(differences)),
    }
    if not np.any(differences):  # no pair differs: nothing to rank
        return {**result, "statistic": None, "p": 1.0}
    test = signed_rank(x, y)
    return {**result, "statistic": float(test.statistic), "p": float(test.pvalue)}


def run_test(test: StudyTest, results: Sequence[RunResult]) -> dict[str, Any]:
    """One of the thesis's tests on the simulated runs."""
    grouped = by_condition(results)
    out: dict[str, Any] = {"name": test.name, "measure": test.measure}
    if test.condition is None:
        a, b = grouped[test.a], grouped[test.b]  # type: ignore[index]
        runs = sorted(set(a) & set(b))
        x = [run_measures(a[r])[test.measure] for r in runs]
        y = [run_measures(b[r])[test.measure] for r in runs]
        out.update({"a": test.a, "b": test.b})
    else:
        runs = sorted(grouped[test.condition])
        per_episode = interactions if test.measure == "interactions" else lambda row: row["return"]
        x, y = [], []
        for r in runs:
            rows = grouped[test.condition][r].episodes
            x.append(sum(per_episode(row) for row in rows[: test.first]))
            y.append(sum(per_episode(row) for row in rows[-test.first :]))
        out.update({"a": f"first {test.first} episodes", "b": f"last {test.first} episodes"})
        out["condition"] = test.condition
    out.update(wilcoxon(x, y))
    out["thesis_p"] = test.thesis_p
    out["thesis_statistic"] = test.thesis_statistic
    return out


def report(study: UserStudy, results: Sequence[RunResult]) -> dict[str, Any]:
    """``study.json``: measures per condition beside the thesis's, participants, tests."""
    grouped = by_condition(results)
    conditions = {}
    for label in study.labels:
        measures = [run_measures(r) for r in grouped.get(label, {}).values()]
        conditions[label] = {
            "runs": len(measures),
            "measures": {
                key: mean_interval([m[key] for m in measures])
                for key in (measures[0] if measures else {})
                if all(m[key] is not None for m in measures)
            },
            "thesis": study.thesis.get(label, {}),
        }
    people = []
    for i in range(study.participants):
        person = participant_of(study, i)
        people.append(
            {
                "participant": i + 1,
                "order": session_order(study, i),
                "presses_per_second": person.presses_per_second,
                "delay": [person.delay_low, person.delay_high],
                "error": person.error,
                "drift": person.drift,
                "drift_strategy": person.drift_strategy,
            }
        )
    return {
        "title": study.title,
        "thesis": study.reference,
        "env": study.env,
        "source": study.source,
        "seed": study.seed,
        "participants": people,
        "conditions": conditions,
        "tests": [run_test(t, results) for t in study.tests],
    }


def _session_rows(study: UserStudy, results: Sequence[RunResult], part: str) -> list[dict]:
    """Episode or evaluation rows with the participant and the condition's session position."""
    rows = []
    for result in results:
        condition = study.condition(result.algorithm)
        runs = condition.runs_of(condition.algorithms[0])
        participant = result.run // runs
        position = session_order(study, participant).index(result.algorithm) + 1
        for row in getattr(result, part):
            rows.append({"participant": participant + 1, "position": position, **row})
    return rows


def run_study(
    study: UserStudy,
    out: str | Path,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    figures: bool = True,
    fresh: bool = False,
) -> tuple[dict[str, Any], int, int]:
    """Run ``study`` into ``out``; returns study.json's content and the runs computed, reused.

    Participants run in parallel (one per worker), each one's runs in session order.
    """
    from tqdm import tqdm

    from simulation.backends import run_jobs
    from simulation.plots import make_figures
    from simulation.simulate import RunStore

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = RunStore(out)
    plans = [session_plan(study, i) for i in range(study.participants)]
    results: dict[tuple[str, int], RunResult] = {}
    sessions, episodes = [], 0
    for i, plan in enumerate(plans):
        done = set()
        for job in plan:
            stored = None if fresh else store.load(job)
            if stored is not None:
                results[(job.label, job.run)] = stored
                done.add((job.label, job.run))
            else:
                episodes += job.experiment.episodes_of(job.spec)
        if len(done) < len(plan):
            sessions.append(ParticipantJob(study, i, frozenset(done)))
    reused = len(results)
    bar = tqdm(
        total=episodes,
        desc=study.name,
        unit="episode",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    jobs = {(j.label, j.run): j for plan in plans for j in plan}
    with bar:
        sessions_done = run_jobs(sessions, backend, workers, address, run_session, bar.update)  # type: ignore[arg-type]
        for session in sessions_done:
            for result in session.runs:
                store.save(result, jobs[(result.algorithm, result.run)])
                results[(result.algorithm, result.run)] = result
            bar.set_postfix_str(f"participant {session.participant + 1} done", refresh=True)
    ordered = [results[(j.label, j.run)] for plan in plans for j in plan]
    combined = study.combined()
    columns = ["participant", "position", *episode_columns(study.env)]
    write_rows(out / "episodes.csv", columns, _session_rows(study, ordered, "episodes"))
    write_rows(
        out / "evaluation.csv",
        ["participant", "position", *EVALUATION_COLUMNS],
        _session_rows(study, ordered, "evaluation"),
    )
    summary = summarize(combined, ordered)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    content = report(study, ordered)
    (out / "study.json").write_text(json.dumps(content, indent=2) + "\n", encoding="utf-8")
    if figures:
        make_figures(combined, ordered, out)
    return content, len(ordered) - reused, reused
