"""Grid search: parsing, expansion per algorithm, the best setting, the written tables."""

from __future__ import annotations

import pytest

from simulation.results import read_csv
from simulation.runner import RunResult
from simulation.sweep import (
    Variant,
    best_rows,
    expand,
    parse_grid,
    run_sweep,
    set_path,
    sweep_rows,
)
from tests.simulation.small import small_experiment


def experiment(**changes):
    return small_experiment("sarsa", "tamer", "advice", **changes)


def test_parse_grid_reads_toml_values():
    grid = parse_grid(["q.alpha=0.01, 0.1", "fusion=ab,cs", "teacher.human.budget=5"])
    assert grid == {"q.alpha": (0.01, 0.1), "fusion": ("ab", "cs"), "teacher.human.budget": (5,)}
    with pytest.raises(ValueError, match="expected key=v1,v2"):
        parse_grid(["q.alpha"])


def test_set_path_makes_a_copy():
    table = {"q": {"alpha": 0.1}}
    changed = set_path(table, ("q", "features", "kind"), "onehot")
    assert changed == {"q": {"alpha": 0.1, "features": {"kind": "onehot"}}}
    assert table == {"q": {"alpha": 0.1}}


def test_each_algorithm_gets_the_combinations_of_its_keys():
    swept, variants = expand(
        experiment(), {"q.alpha": [0.05, 0.1], "f.alpha": [0.01, 0.1, 0.5], "a.alpha": [0.01]}
    )
    by_base: dict[str, list[Variant]] = {}
    for v in variants:
        by_base.setdefault(v.base, []).append(v)
    assert len(by_base["SARSA"]) == 2
    assert len(by_base["TAMER"]) == 3
    assert len(by_base["Advice"]) == 1
    assert by_base["TAMER"][2].label == "TAMER f.alpha=0.5"
    assert swept.algorithm("TAMER f.alpha=0.5").config == {"f": {"alpha": 0.5}}
    # Variants keep their base's seeds: settings meet the same start states and teacher draws.
    assert swept.algorithm("TAMER f.alpha=0.5").seed_label == "TAMER"


def test_teacher_keys_apply_to_interactive_algorithms_and_labels_scope_keys():
    swept, variants = expand(
        experiment(), {"teacher.human.error": [0.0, 0.2], "Advice:a.alpha": [0.01, 0.1]}
    )
    counts = {}
    for v in variants:
        counts[v.base] = counts.get(v.base, 0) + 1
    assert counts == {"SARSA": 1, "TAMER": 2, "Advice": 4}
    spec = swept.algorithm("TAMER teacher.human.error=0.2")
    assert spec.teacher.human == {"error": 0.2}


@pytest.mark.parametrize(
    ("grid", "message"),
    [
        ({}, "needs a grid"),
        ({"alpha": [0.1]}, "expected a path starting with one of"),
        ({"Nobody:q.alpha": [0.1]}, "no algorithm labelled 'Nobody'"),
        ({"a_s.alpha": [0.1]}, "applies to none of the algorithms"),
        ({"teacher.humane.error": [0.1]}, "expected teacher."),
        ({"f.alpah": [0.1]}, "alpah"),
        ({"teacher.human.error": [3.0]}, "error"),
    ],
)
def test_bad_grids(grid, message):
    with pytest.raises(ValueError, match=message):
        expand(experiment(), grid)


def _result(label, run, train, evaluation):
    return RunResult(
        label,
        run,
        [{"return": r} for r in train],
        [{"return": r, "success": None} for r in evaluation],
    )


def test_best_setting_by_hand():
    base = experiment(algorithms=[{"label": "TAMER", "algorithm": "tamer"}])
    swept, variants = expand(base, {"f.alpha": [0.01, 0.1]})
    results = [
        _result("TAMER f.alpha=0.01", 0, [-10.0, 0.0], [20.0, 30.0]),
        _result("TAMER f.alpha=0.01", 1, [-20.0, 0.0], [30.0, 40.0]),
        _result("TAMER f.alpha=0.1", 0, [0.0, 10.0], [10.0, 10.0]),
        _result("TAMER f.alpha=0.1", 1, [0.0, 20.0], [10.0, 20.0]),
    ]
    rows = sweep_rows(swept, variants, results, "eval")
    # Per-run eval scores 25, 35 and 10, 15: means 30 and 12.5.
    assert [r["score"] for r in rows] == [30.0, 12.5]
    # sd of (25, 35) = 5 sqrt(2); half width 1.96 * 5 sqrt(2) / sqrt(2) = 9.8.
    assert rows[0]["score_ci95_low"] == pytest.approx(30.0 - 9.79982)
    (best,) = best_rows(rows)
    assert best["f.alpha"] == 0.01
    train = sweep_rows(swept, variants, results, "train")
    assert [r["score"] for r in train] == [-7.5, 7.5]
    assert best_rows(train)[0]["f.alpha"] == 0.1


def test_run_sweep_writes_tables(tmp_path):
    outcome = run_sweep(experiment(), {"f.alpha": [0.05, 0.1]}, tmp_path, workers=1, progress=False)
    rows = read_csv(tmp_path / "sweep.csv")
    assert [r["variant"] for r in rows] == [
        "SARSA",
        "TAMER f.alpha=0.05",
        "TAMER f.alpha=0.1",
        "Advice",
    ]
    best = read_csv(tmp_path / "best.csv")
    assert [r["algorithm"] for r in best] == ["SARSA", "TAMER", "Advice"]
    assert {(tmp_path / f"sweep.{ext}").exists() for ext in ("png", "svg")} == {True}
    assert (tmp_path / "best" / "learning_curves.png").exists()
    assert outcome.computed == 8
    # The variant with the default value has exactly the numbers of the unswept algorithm.
    from simulation.simulate import run_experiment

    plain = run_experiment(experiment(), tmp_path / "plain", workers=1, progress=False)
    tamer = next(r for r in outcome.rows if r["variant"] == "TAMER f.alpha=0.1")
    assert tamer["eval_return_mean"] == plain.summary["algorithms"]["TAMER"]["eval_return_mean"]
