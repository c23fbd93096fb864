"""Running an experiment into a directory: the outputs, and resuming without recomputing."""

from __future__ import annotations

import dataclasses
import json

import pytest

from simulation.results import read_csv
from simulation.runner import run_job
from simulation.simulate import RunStore, run_experiment, slug
from tests.simulation.small import small_experiment


class Counting:
    """A job function that counts its calls (in this process: workers=1)."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.calls: list[tuple[str, int]] = []
        self.fail_after = fail_after

    def __call__(self, job, progress=None):
        if self.fail_after is not None and len(self.calls) >= self.fail_after:
            raise KeyboardInterrupt
        self.calls.append((job.label, job.run))
        return run_job(job, progress)


def run(experiment, out, function, **kw):
    return run_experiment(experiment, out, workers=1, progress=False, function=function, **kw)


def test_outputs(tmp_path):
    outcome = run(small_experiment(), tmp_path, run_job)
    names = {p.name for p in tmp_path.iterdir()}
    for stem in ("learning_curves", "evaluation", "interactions"):
        assert {f"{stem}.png", f"{stem}.svg"} <= names
    assert {"episodes.csv", "evaluation.csv", "summary.json", "experiment.json"} <= names
    assert len(read_csv(tmp_path / "episodes.csv")) == 2 * 2 * 3
    assert len(read_csv(tmp_path / "evaluation.csv")) == 2 * 2 * 2
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary == outcome.summary
    assert len(summary["algorithms"]["TAMER"]["train_return_mean"]) == 3
    described = json.loads((tmp_path / "experiment.json").read_text())
    assert described["algorithms"]["SARSA"]["config"]["q"]["alpha"] == 0.1
    assert described["step_wait"] == 0.5


def test_completed_runs_are_not_recomputed(tmp_path):
    experiment = small_experiment()
    first = Counting()
    run(experiment, tmp_path, first)
    assert len(first.calls) == 4
    again = Counting()
    outcome = run(experiment, tmp_path, again)
    assert again.calls == []
    assert (outcome.computed, outcome.reused) == (0, 4)
    # More runs: only the new ones are computed.
    more = Counting()
    run(experiment.with_budget(runs=3), tmp_path, more)
    assert sorted(more.calls) == [("SARSA", 2), ("TAMER", 2)]


def test_an_interrupted_experiment_resumes(tmp_path):
    experiment = small_experiment()
    with pytest.raises(KeyboardInterrupt):
        run(experiment, tmp_path, Counting(fail_after=3))
    resumed = Counting()
    outcome = run(experiment, tmp_path, resumed)
    assert resumed.calls == [("TAMER", 1)]
    # The resumed experiment has the numbers of one that never stopped.
    whole = run(experiment, tmp_path / "whole", run_job)
    assert (
        outcome.summary["algorithms"]["TAMER"]["train_return_mean"]
        == (whole.summary["algorithms"]["TAMER"]["train_return_mean"])
    )


def test_a_changed_setting_recomputes_that_algorithm_only(tmp_path):
    experiment = small_experiment()
    run(experiment, tmp_path, run_job)
    specs = tuple(
        dataclasses.replace(s, config={"f": {"alpha": 0.5}}) if s.label == "TAMER" else s
        for s in experiment.algorithms
    )
    counting = Counting()
    run(dataclasses.replace(experiment, algorithms=specs), tmp_path, counting)
    assert sorted(counting.calls) == [("TAMER", 0), ("TAMER", 1)]


def test_fresh_recomputes_everything(tmp_path):
    experiment = small_experiment()
    run(experiment, tmp_path, run_job)
    counting = Counting()
    run(experiment, tmp_path, counting, fresh=True)
    assert len(counting.calls) == 4


def test_run_files_have_one_name_per_label(tmp_path):
    assert slug("Sim TAMER").startswith("sim-tamer-")
    assert slug("SARSA(λ) α = 0.5/8") != slug("SARSA(λ) α = 0.5-8")
    experiment = small_experiment()
    run(experiment, tmp_path, run_job)
    store = RunStore(tmp_path)
    from simulation.runner import jobs_of

    for job in jobs_of(experiment):
        assert store.load(job) is not None
