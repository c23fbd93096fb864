"""Figures: written as PNG and SVG; the running mean by hand."""

from __future__ import annotations

import numpy as np
import pytest

from simulation.experiment import experiment_from_dict
from simulation.plots import make_figures, running_mean
from simulation.runner import RunResult


def test_running_mean_by_hand():
    values = np.array([[1.0, 3.0, 5.0, 7.0]])
    assert running_mean(values, 2).tolist() == [[1.0, 2.0, 4.0, 6.0]]
    assert running_mean(values, 3).tolist() == [[1.0, 2.0, 3.0, 5.0]]
    assert running_mean(values, 1).tolist() == values.tolist()


def _results(label, n_runs, returns):
    out = []
    for run in range(n_runs):
        episodes = [
            {"return": r + run, "feedback_good": 2, "feedback_bad": 1, "advice_up": 0}
            for r in returns
        ]
        evaluation = [{"return": float(v), "success": None} for v in (15.0, 15.0, 0.0)]
        out.append(RunResult(label, run, episodes, evaluation))
    return out


@pytest.mark.parametrize("evaluation", ["boxplot", "histogram"])
def test_figures_are_png_and_svg(tmp_path, evaluation):
    experiment = experiment_from_dict(
        {
            "env": "taxi",
            "runs": 3,
            "episodes": 4,
            "eval_episodes": 3,
            "plots": {"evaluation": evaluation, "smooth": 2},
            "algorithms": [
                {"label": "SARSA", "algorithm": "sarsa"},
                {"label": "TAMER", "algorithm": "tamer"},
            ],
        }
    )
    results = _results("SARSA", 3, [-15.0, 0.0, 0.0, 1.0]) + _results("TAMER", 3, [0, 3, 15, 15])
    paths = make_figures(experiment, results, tmp_path)
    assert sorted(p.name for p in paths) == sorted(
        f"{stem}.{ext}"
        for stem in ("learning_curves", "evaluation", "interactions")
        for ext in ("png", "svg")
    )
    for path in paths:
        data = path.read_bytes()
        if path.suffix == ".png":
            assert data.startswith(b"\x89PNG")
        else:
            assert b"<svg" in data[:400]
