"""docs/results.md shows what the experiment files give today.

``coachable results`` keeps every run's numbers in docs/results/<experiment>.json and renders the
tables from them. The default suite computes the first run of every algorithm of the gridworld
and the taxi again, at the documents' budget and seed, and checks its numbers against the file
(a code change that moves any number moves these); it checks that the tables in docs/results.md
are what the stored numbers render to. ``-m slow`` computes every run of the first seed again.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from simulation.experiment import load_experiment
from simulation.report import block_of, load_budget, load_evidence, render_table
from simulation.reproductions import REPRODUCTIONS
from simulation.runner import Job, run_job

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
REGENERATE = "regenerate with: coachable results {name}"


def _check_runs(name: str, runs: range | None) -> None:
    seeds, evidence = load_evidence(DOCS, name)
    reproduction = REPRODUCTIONS[name]
    experiment = dataclasses.replace(
        load_experiment(ROOT / "experiments" / f"{name}.toml"), seed=seeds[0]
    ).with_budget(**load_budget(DOCS, name))
    for spec in experiment.algorithms:
        stored = evidence.runs[spec.label][seeds[0]]
        for run in runs if runs is not None else range(experiment.runs_of(spec)):
            result = run_job(Job(experiment, spec.label, run))
            numbers = reproduction.evidence({seeds[0]: [result]}).runs[spec.label][seeds[0]][0]
            assert numbers == pytest.approx(stored[run], abs=1e-6), (
                f"{name}, {spec.label}, seed {seeds[0]}, run {run}: docs/results/{name}.json "
                f"is not current; {REGENERATE.format(name=name)}"
            )


@pytest.mark.parametrize("name", ["gridworld", "taxi"])
def test_the_documented_runs_are_what_the_code_gives_today(name):
    _check_runs(name, range(1))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["gridworld", "taxi", "mountain_car"])
def test_every_documented_run_of_the_first_seed_is_current(name):
    _check_runs(name, None)


@pytest.mark.parametrize("name", list(REPRODUCTIONS))
def test_the_tables_in_results_md_render_the_stored_numbers(name):
    seeds, evidence = load_evidence(DOCS, name)
    experiment = load_experiment(ROOT / "experiments" / f"{name}.toml").with_budget(
        **load_budget(DOCS, name)
    )
    expected = render_table(experiment, REPRODUCTIONS[name].claims(evidence), seeds, seeds[0])
    document = (DOCS / "results.md").read_text(encoding="utf-8")
    assert block_of(document, name) == expected, REGENERATE.format(name=name)
    assert len(seeds) >= 3
    for label, by_seed in evidence.runs.items():
        assert sorted(by_seed) == seeds, label
    for figure in ("learning_curves", "evaluation"):
        assert (DOCS / "figures" / f"{name}_{figure}.png").is_file()
