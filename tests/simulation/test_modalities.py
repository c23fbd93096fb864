"""The modality comparison runs: every kind of input at equal effort, counted per episode."""

import dataclasses

import pytest

from simulation.effort import effort_figure, effort_table
from simulation.experiment import load_experiment
from simulation.results import read_csv
from simulation.simulate import run_experiment

TINY = ("SARSA (no input)", "TAMER", "Preferences", "COACH")


def tiny(path, labels=TINY):
    experiment = load_experiment(path)
    keep = tuple(s for s in experiment.algorithms if labels is None or s.label in labels)
    experiment = dataclasses.replace(experiment, algorithms=keep)
    return experiment.with_budget(runs=1, episodes=2, eval_episodes=1)


def test_a_tiny_budget_of_the_modalities_file_runs_and_counts_effort(tmp_path):
    grid = tiny("experiments/modalities_gridworld.toml")
    outcome = run_experiment(grid, tmp_path / "grid", workers=1, progress=False, figures=False)
    rows = read_csv(tmp_path / "grid" / "episodes.csv")
    by_label = {}
    for row in rows:
        by_label.setdefault(row["algorithm"], []).append(row)
    assert set(by_label) == {spec.label for spec in grid.algorithms}
    # The same inputs per episode: at most 2 for every taught algorithm, none for SARSA.
    for label, episodes in by_label.items():
        inputs = [int(r["inputs"]) for r in episodes]
        if "," not in label:
            assert max(inputs) <= 2, label
    assert all(int(r["inputs"]) == 0 for r in by_label["SARSA (no input)"])
    # Preferences: queries after every episode; answers arrive while the next episode runs.
    prefs = by_label["Preferences"]
    assert [int(r["queries"]) for r in prefs] == [2, 2]
    assert int(prefs[1]["answers"]) == 2 and float(prefs[1]["teacher_seconds"]) > 2 * 5.0
    presses = by_label["TAMER"]
    assert all(float(r["teacher_seconds"]) == int(r["inputs"]) * 1.0 for r in presses)
    table = effort_table(grid, outcome.results)
    assert table.count("\n") == len(grid.algorithms) + 1
    assert effort_figure(grid, outcome.results, tmp_path / "effort.png").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("env", ["gridworld", "mountain_car"])
def test_every_algorithm_of_the_modalities_files_runs(tmp_path, env):
    experiment = tiny(f"experiments/modalities_{env}.toml", labels=None)
    run_experiment(experiment, tmp_path, workers=1, progress=False, figures=False)
    rows = read_csv(tmp_path / "episodes.csv")
    assert {r["algorithm"] for r in rows} == {s.label for s in experiment.algorithms}
