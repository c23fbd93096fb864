"""docs/environments.md's walk-through: a package of one's own, outside the repository, runs."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np

from envs import resolve_env
from simulation.experiment import load_experiment
from simulation.runner import jobs_of, run_job

DOC = Path(__file__).resolve().parents[2] / "docs" / "environments.md"


def write_walkthrough(folder: Path) -> Path:
    """The files of the walk-through, as the page gives them, under ``folder``."""
    blocks = re.findall(r"```\w+ file=(\S+)\n(.*?)```", DOC.read_text(), flags=re.S)
    assert {name for name, _ in blocks} == {
        "labenvs/corridor.py",
        "labenvs/__init__.py",
        "labenvs/teacher.py",
        "corridor.toml",
    }
    for name, text in blocks:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return folder / "corridor.toml"


def test_the_walkthrough_runs_from_a_folder_outside_the_repository(tmp_path, monkeypatch):
    experiment_file = write_walkthrough(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        spec = resolve_env("labenvs:labenvs/Corridor-v0", {"length": 8})
        assert spec.study.max_steps == 50  # from the package's registration
        experiment = load_experiment(experiment_file).with_budget(runs=1, episodes=5)
        study = experiment.env_spec.study
        assert [a.label["de"] for a in study.actions] == ["Links", "Bleiben", "Rechts"]
        assert study.noop_action == 1 and study.success == "terminated"
        frame = experiment.env_spec.make()
        frame.reset(seed=0)
        assert frame.render().shape == (40, 320, 3)
        for job in jobs_of(experiment):
            result = run_job(job)
            # Taught to walk right, each reaches the door from every start in evaluation.
            assert all(row["success"] for row in result.evaluation), job.label
            assert np.mean([row["return"] for row in result.evaluation]) > 0
    finally:
        for name in [m for m in sys.modules if m == "labenvs" or m.startswith("labenvs.")]:
            del sys.modules[name]
