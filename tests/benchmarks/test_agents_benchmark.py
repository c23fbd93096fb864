"""The agents benchmark runs end to end with a tiny budget and reports sensible rows."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

from agents.registry import ALGORITHMS

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "agents.py"


def _load():
    # Loaded from its path under another name: as "agents" it would shadow the agents package.
    spec = importlib.util.spec_from_file_location("benchmark_agents", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


bench = _load()


def _positive(rows, key="steps_per_s"):
    return all(math.isfinite(row[key]) and row[key] > 0 for row in rows)


def test_sarsa_rows_compare_the_framework_with_the_minimal_loop():
    rows = bench.sarsa_rows(steps=300, repeats=1)
    assert [row["name"] for row in rows] == [
        "minimal numpy loop",
        "TileCoding + SarsaLambda, same loop",
        "make_agent('sarsa') in run_episode",
    ]
    assert _positive(rows)
    assert rows[0]["relative"] == 1.0
    assert rows[2]["relative"] == pytest.approx(rows[2]["steps_per_s"] / rows[0]["steps_per_s"])


def test_algorithm_rows_cover_every_linear_algorithm_with_its_teacher():
    rows = bench.algorithm_rows(steps=300, repeats=1)
    linear = [name for name in ALGORITHMS if name not in ("dqn", "deep_tamer", "deep_advice")]
    assert [row["name"].split(" ")[0] for row in rows[1:]] == linear
    assert _positive(rows)
    by_name = {row["name"].split(" ")[0]: row for row in rows[1:]}
    assert by_name["sarsa"]["teacher"] == "none"
    assert by_name["sarsa"]["interactions"] == 0.0
    assert by_name["sim"]["teacher"] == "feedback+advice"
    # The Mountain Car oracle is asked with probability 0.05 per step and kind.
    assert 0.0 < by_name["tamer"]["interactions"] < 0.2


def test_deep_rows_and_dqn_updates_have_their_names_and_positive_rates():
    rows = bench.deep_rows(steps=40, repeats=1, max_steps=20)
    assert [row["name"] for row in rows] == [
        "dqn (Double DQN)",
        "deep_tamer (DeepTAMER)",
        "deep_advice (DeepAdvice)",
    ]
    assert _positive(rows)
    updates = bench.dqn_update_rows(updates=20, repeats=1, warmup=5)
    assert [row["name"] for row in updates] == [
        "coachable DoubleDQN.update",
        "plain torch loop, Adam",
        "plain torch loop, fused Adam",
    ]
    assert _positive(updates, "updates_per_s")
    assert updates[2]["relative"] == 1.0


def test_credit_rows_run_every_episode_to_its_limit_with_feedback_credited():
    rows = bench.credit_rows(steps=60, repeats=1, lengths=(20, 60))
    assert [row["length"] for row in rows] == [20, 60]
    assert _positive(rows)
    # The coasting teacher keeps the car in the valley: no episode ends before its limit.
    assert [row["steps_per_episode"] for row in rows] == [20, 60]
    # Feedback 0.3 s after a 68 ms step, window 0.2-0.9 s: about 0.7 / 0.068 steps share it.
    assert all(8 <= row["credited"] <= 12 for row in rows)
    assert rows[0]["relative"] == 1.0


def test_main_prints_only_the_chosen_section(capsys):
    bench.main(["--only", "sarsa", "--steps", "200", "--repeats", "1"])
    out = capsys.readouterr().out
    assert "minimal numpy loop" in out
    assert "vs minimal" in out
    assert "Credit assignment" not in out


def test_unknown_section_is_refused(capsys):
    with pytest.raises(SystemExit):
        bench.main(["--only", "sarsa,everything"])
    assert "everything" in capsys.readouterr().err
