"""Running an experiment into a directory, resumably.

Each finished job is written at once to ``DIR/runs/<algorithm>/run-NNN.json`` together with a
fingerprint of everything its numbers depend on. Run again into the same directory, an
experiment computes only the jobs whose file is missing or whose fingerprint no longer matches
(a changed setting), so an interrupted experiment resumes where it stopped, and raising
``--runs`` adds runs without redoing the old ones.
"""

from __future__ import annotations

import dataclasses
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from simulation.backends import JobFunction, run_jobs
from simulation.experiment import Experiment
from simulation.runner import (
    Job,
    RunResult,
    job_fingerprint,
    jobs_of,
    label_key,
    resolved_config,
    run_job,
)


def slug(label: str) -> str:
    """A file-system name for an algorithm label: "Sim TAMER" -> "sim-tamer-<crc>".

    The checksum of the label keeps labels apart that differ only in characters the name drops.
    """
    text = re.sub(r"[^a-z0-9.=]+", "-", label.lower()).strip("-") or "algorithm"
    return f"{text}-{label_key(label):08x}"


class RunStore:
    """The per-job result files of one output directory."""

    def __init__(self, out: Path) -> None:
        self.root = Path(out) / "runs"

    def path(self, job: Job) -> Path:
        """Where the result of ``job`` is kept."""
        return self.root / slug(job.label) / f"run-{job.run:03d}.json"

    def load(self, job: Job) -> RunResult | None:
        """The stored result of ``job`` if there is one computed with the same settings."""
        path = self.path(job)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError):
            return None
        result = RunResult.from_json(data)
        if result.fingerprint != job_fingerprint(job) or result.algorithm != job.label:
            return None
        return result

    def save(self, result: RunResult, job: Job) -> None:
        """Keep ``result``; written to a temporary file first so a crash leaves no half file."""
        path = self.path(job)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(result.to_json()), encoding="utf-8")
        tmp.replace(path)


@dataclass
class Outcome:
    """What :func:`run_experiment` did: all results, and how many jobs it computed now."""

    results: list[RunResult]
    computed: int
    reused: int
    summary: dict[str, Any]
    removed_figures: list[Path] = dataclasses.field(default_factory=list)
    """A previous run's figures deleted because this run drew none (``figures=False``)."""


def describe(experiment: Experiment) -> dict[str, Any]:
    """The experiment with every algorithm's full configuration, for ``experiment.json``."""
    from envs import study_info

    study = study_info(experiment.env_spec)
    return {
        "title": experiment.title,
        "thesis": experiment.thesis,
        "env": experiment.env,
        "source": experiment.source,
        "seed": experiment.seed,
        "eval_episodes": experiment.eval_episodes,
        "step_wait": experiment.step_wait or study.step_wait_ms / 1000.0,
        "interaction_limit": experiment.interaction_limit,
        "algorithms": {
            spec.label: {
                "algorithm": spec.algorithm,
                "runs": experiment.runs_of(spec),
                "episodes": experiment.episodes_of(spec),
                "eval_model": spec.eval_model,
                "teacher": dataclasses.asdict(experiment.teacher_of(spec)),
                "config": resolved_config(experiment, spec),
            }
            for spec in experiment.algorithms
        },
    }


def run_experiment(
    experiment: Experiment,
    out: str | Path,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = True,
    figures: bool = True,
    fresh: bool = False,
    function: JobFunction = run_job,
) -> Outcome:
    """Run ``experiment`` into ``out``: results, CSVs, summary.json and figures.

    Jobs already stored in ``out`` with the same settings are reused unless ``fresh``. Without
    ``figures``, a previous run's figures in ``out`` are deleted rather than left beside the new
    numbers.
    """
    from tqdm import tqdm

    from simulation.plots import make_figures, remove_figures
    from simulation.results import write_results

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "experiment.json").write_text(
        json.dumps(describe(experiment), indent=2, default=str) + "\n", encoding="utf-8"
    )
    store = RunStore(out)
    jobs = jobs_of(experiment)
    results: dict[tuple[str, int], RunResult] = {}
    todo: list[Job] = []
    for job in jobs:
        stored = None if fresh else store.load(job)
        if stored is None:
            todo.append(job)
        else:
            results[(job.label, job.run)] = stored
    by_key = {(job.label, job.run): job for job in todo}
    # The bar counts training episodes, so that its ETA is there long before the first run ends.
    bar = tqdm(
        total=sum(experiment.episodes_of(job.spec) for job in todo),
        desc=experiment.name,
        unit="episode",
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    done = 0
    with bar:
        for result in run_jobs(todo, backend, workers, address, function, bar.update):
            job = by_key[(result.algorithm, result.run)]
            store.save(result, job)
            results[(job.label, job.run)] = result
            done += 1
            bar.set_postfix_str(f"{done}/{len(todo)} runs, last {result.algorithm}", refresh=True)
    ordered = [results[(job.label, job.run)] for job in jobs]
    summary = write_results(experiment, ordered, out)
    removed = []
    if figures:
        make_figures(experiment, ordered, out)
    else:
        removed = remove_figures(out)
    return Outcome(
        ordered,
        computed=len(todo),
        reused=len(jobs) - len(todo),
        summary=summary,
        removed_figures=removed,
    )
