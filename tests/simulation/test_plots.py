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


# -- Figures for papers -------------------------------------------------------------------------

import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from PIL import Image  # noqa: E402

from simulation.plots import (  # noqa: E402
    clipped_band,
    learning_curves,
    setting_label,
    sweep_figure,
)

ROOT = Path(__file__).resolve().parents[2]
TINY = """
title = "tiny"
env = "gridworld"
runs = 2
episodes = 3
eval_episodes = 1
[[algorithms]]
label = "SARSA"
algorithm = "sarsa"
[[algorithms]]
label = "Advice AB"
algorithm = "sim_advice"
[[algorithms]]
label = "Advice CS"
algorithm = "sim_advice"
fusion = "cs"
"""
FIGURES = sorted(
    f"{s}.{e}" for s in ("learning_curves", "evaluation", "interactions") for e in ("png", "svg")
)


def simulate(path: Path, out: Path, *options: str) -> subprocess.CompletedProcess:
    """``coachable simulate PATH --out OUT`` in its own process."""
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "coachable",
            "simulate",
            str(path),
            "--out",
            str(out),
            "--quiet",
            "--workers",
            "1",
            *options,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return done


def figure_files(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.suffix in (".png", ".svg"))


def svg_texts(path: Path, group: str) -> list[str]:
    """The texts matplotlib wrote (as comments) in the SVG groups ``group_1``, ``group_2``..."""
    svg = path.read_text()
    return [
        m.group(1) for m in re.finditer(rf'<g id="{group}_\d+">.*?<!-- (.*?) -->', svg, flags=re.S)
    ]


def test_identical_runs_give_identical_figures_and_no_figures_deletes_the_old(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    first, second = tmp_path / "first", tmp_path / "second"
    simulate(path, first)
    simulate(path, second)
    assert figure_files(first) == figure_files(second) == FIGURES
    for name in FIGURES:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
    svg = (first / "learning_curves.svg").read_text()
    assert "<dc:date>" not in svg
    with Image.open(first / "learning_curves.png") as png:
        assert [round(d) for d in png.info["dpi"]] == [200, 200]
    # Three episodes: the ticks are episodes 1, 2, 3, never 1.5.
    assert svg_texts(first / "learning_curves.svg", "xtick") == ["1", "2", "3"]
    assert svg_texts(first / "interactions.svg", "xtick") == ["1", "2", "3"]

    done = simulate(path, first, "--no-figures")
    assert figure_files(first) == []
    assert "deleted the previous run's figures" in done.stdout
    assert (first / "episodes.csv").exists()


def test_curves_that_coincide_stay_apart_and_the_band_stays_within_the_returns(tmp_path):
    experiment = experiment_from_dict(
        {
            "env": "mountain_car",
            "runs": 4,
            "episodes": 40,
            "eval_episodes": 0,
            "algorithms": [
                {"label": "Advice AB", "algorithm": "sim_advice"},
                {"label": "Advice CS", "algorithm": "sim_advice", "fusion": "cs"},
            ],
        }
    )
    # Three runs at the floor of -200 and one at -100: the Gaussian interval's low end of the
    # mean -175 is -175 - 1.96 * 50 / 2 = -224, a return no episode can have.
    runs = [[-200.0] * 40] * 3 + [[-100.0] * 40]
    results = [
        RunResult(label, run, [{"return": r} for r in returns], [])
        for label in ("Advice AB", "Advice CS")
        for run, returns in enumerate(runs)
    ]
    fig = learning_curves(experiment, results)
    ax = fig.axes[0]
    lines = ax.get_lines()
    assert [line.get_ydata()[0] for line in lines] == [-175.0, -175.0]  # they coincide
    assert len({(line.get_linestyle(), line.get_marker()) for line in lines}) == 2
    assert lines[0].get_markevery() != lines[1].get_markevery()  # markers side by side
    for band in ax.collections:
        y = band.get_paths()[0].vertices[:, 1]
        assert y.min() == -200.0 and y.max() == pytest.approx(-175.0 + 1.959963984540054 * 25)
    assert "clipped to the runs' range" in ax.get_title()
    make_figures(experiment, results, tmp_path)
    assert not (tmp_path / "evaluation.png").exists()


def test_clipped_band_by_hand():
    values = np.array([[-200.0, 0.0], [-100.0, 10.0]])
    low, high = clipped_band(np.array([-250.0, 1.0]), np.array([-50.0, 20.0]), values)
    assert low.tolist() == [-200.0, 1.0] and high.tolist() == [-100.0, 10.0]


def test_sweep_axes_are_labelled_in_words_with_units(tmp_path):
    from simulation.plots import save

    experiment = experiment_from_dict(
        {"env": "gridworld", "algorithms": [{"label": "TAMER", "algorithm": "tamer"}]}
    )
    rows = [
        {
            "algorithm": "TAMER",
            "f.alpha": a,
            "teacher.human.delay_high": d,
            "score": s,
            "score_ci95_low": s - 5,
            "score_ci95_high": s + 5,
            "score_run_min": s - 1,
            "score_run_max": s + 1,
        }
        for a, d, s in [(0.01, 0.0, 10.0), (0.1, 0.0, 20.0), (0.01, 2.0, 5.0), (0.1, 2.0, 8.0)]
    ]
    paths = save(
        sweep_figure(experiment, rows, ["f.alpha", "teacher.human.delay_high"], "eval"),
        tmp_path,
        "sweep",
    )
    svg = next(p for p in paths if p.suffix == ".svg").read_text()
    assert "<!-- F (feedback): learning rate α -->" in svg
    assert "<!-- teacher: longest reaction delay (s) -->" in svg
    assert "<!-- f.alpha -->" not in svg
    assert setting_label("Advice:a.alpha") == "Advice: A (advice): learning rate α"
    assert setting_label("q.lam") == "Q (reward): trace decay λ"
    assert setting_label("something.new") == "something.new"
