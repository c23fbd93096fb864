"""``coachable simulate`` and ``coachable sweep`` end to end, including their errors."""

from __future__ import annotations

import json

from coachable.cli import main
from simulation.results import read_csv

EXPERIMENT = """
title = "tiny"
env = "gridworld"
runs = 5
episodes = 50
[[algorithms]]
label = "SARSA"
algorithm = "sarsa"
[[algorithms]]
label = "Advice"
algorithm = "advice"
"""
SMALL = ("--runs", "2", "--episodes", "3", "--eval-episodes", "1")
"""Two runs of three episodes, one evaluation episode each."""


def command(name: str, path, out, *options: str) -> list[str]:
    """The command line of ``coachable NAME``, quiet and in this process."""
    return [name, str(path), "--out", str(out), *options, "--quiet", "--workers", "1"]


def test_simulate(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(EXPERIMENT)
    out = tmp_path / "out"
    args = command("simulate", path, out, *SMALL)
    assert main(args) == 0
    printed = capsys.readouterr()
    assert "SARSA" in printed.out and "Advice" in printed.out
    assert "4 runs computed, 0 reused" in printed.err
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["algorithms"]) == ["SARSA", "Advice"]
    assert len(summary["algorithms"]["SARSA"]["train_return_mean"]) == 3
    assert len(read_csv(out / "evaluation.csv")) == 4
    assert (out / "learning_curves.svg").exists()
    # Run again: everything is resumed.
    assert main(args) == 0
    assert "0 runs computed, 4 reused" in capsys.readouterr().err


def test_simulate_one_algorithm_without_figures(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(EXPERIMENT)
    out = tmp_path / "out"
    options = ("--runs", "1", "--episodes", "2", "--algorithms", "Advice", "--no-figures")
    args = command("simulate", path, out, *options)
    assert main(args) == 0
    assert list(json.loads((out / "summary.json").read_text())["algorithms"]) == ["Advice"]
    assert not (out / "learning_curves.png").exists()


def test_simulate_errors_name_the_problem(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(EXPERIMENT.replace("episodes = 50", "episodse = 50"))
    assert main(["simulate", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "episodse" in err and "bad.toml" in err and "did you mean 'episodes'" in err
    good = tmp_path / "tiny.toml"
    good.write_text(EXPERIMENT)
    assert main(["simulate", str(good), "--out", str(tmp_path / "o"), "--algorithms", "DQN"]) == 2
    assert "no algorithm labelled DQN" in capsys.readouterr().err
    assert main(["simulate", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2


def test_sweep(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(EXPERIMENT)
    out = tmp_path / "sweep"
    args = command("sweep", path, out, *SMALL, "--grid", "a.alpha=0.01,0.1", "--score", "train")
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "best setting per algorithm" in printed
    assert "score (train)" in printed
    best = read_csv(out / "best.csv")
    assert [r["algorithm"] for r in best] == ["SARSA", "Advice"]
    rows = read_csv(out / "sweep.csv")
    advice = [r for r in rows if r["algorithm"] == "Advice"]
    assert best[1]["score"] == max((r["score"] for r in advice), key=float)
    assert main(["sweep", str(path), "--out", str(out), "--grid", "w.alpha=1"]) == 2
    assert "grid key 'w.alpha'" in capsys.readouterr().err
