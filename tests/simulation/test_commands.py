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


def test_results_regenerates_the_tables_between_their_markers(tmp_path, capsys):
    from simulation.report import begin_marker, end_marker

    docs = tmp_path / "docs"
    docs.mkdir()
    prose = "# Results\n\nHand-written prose.\n\n"
    (docs / "results.md").write_text(
        prose + f"{begin_marker('gridworld')}\nold numbers\n{end_marker('gridworld')}\n\nMore.\n"
    )
    budget = ("--runs", "1", "--episodes", "2", "--eval-episodes", "1", "--no-figures")
    out = tmp_path / "runs"
    args = ["results", "gridworld", "--seeds", "3", "--first-seed", "5", *budget]
    assert main([*args, "--out", str(out), "--docs", str(docs), "--quiet", "--workers", "1"]) == 0
    assert "gridworld: 3 seeds" in capsys.readouterr().out
    document = (docs / "results.md").read_text()
    assert document.startswith(prose) and document.endswith("\n\nMore.\n")
    assert "old numbers" not in document
    assert "Experiment seeds 5, 6, 7 (3 seeds; each 1 runs of 2 episodes" in document
    assert "| SARSA only learns to find the lower goals. |" in document
    data = json.loads((docs / "results" / "gridworld.json").read_text())
    assert data["seeds"] == [5, 6, 7]
    assert sorted(data["runs"]["TAMER"]) == ["5", "6", "7"]
    assert len(data["runs"]["TAMER"]["6"]) == 1
    assert not (docs / "figures" / "gridworld_learning_curves.png").exists()
    assert sorted(p.name for p in out.iterdir()) == ["gridworld"]
    assert sorted(p.name for p in (out / "gridworld").iterdir()) == ["seed-5", "seed-6", "seed-7"]


def test_results_errors_name_the_argument(tmp_path, capsys):
    assert main(["results", "human_teacher", "--docs", str(tmp_path)]) == 2
    assert "EXPERIMENT: no claims are defined for human_teacher" in capsys.readouterr().err
    assert main(["results", "gridworld", "--seeds", "0", "--docs", str(tmp_path)]) == 2
    assert "--seeds: expected at least 1, got 0" in capsys.readouterr().err
