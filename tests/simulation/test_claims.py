"""The statistics behind docs/results.md, computed by hand; the evidence a run is reduced to."""

from __future__ import annotations

import math

import pytest

from simulation.claims import count, over_seeds, paired
from simulation.evidence import Evidence, first_episode_above, run_numbers
from simulation.runner import RunResult


def test_over_seeds_is_the_mean_with_a_student_t_interval():
    # Mean 2, sd 1, n 3: half width t(0.975, 2) * 1 / sqrt(3) = 4.302653 / 1.732051 = 2.484138.
    estimate = over_seeds([1.0, 2.0, 3.0])
    assert (estimate.mean, estimate.n) == (2.0, 3)
    assert estimate.low == pytest.approx(2.0 - 2.484138, abs=1e-6)
    assert estimate.high == pytest.approx(2.0 + 2.484138, abs=1e-6)
    assert estimate.text() == "2.0 [−0.5, 4.5]"
    # A rate's interval stays within [0, 1]: mean 0.01, sd 0.01 sqrt(3), so sd / sqrt(n) = 0.01.
    rate = over_seeds([0.0, 0.0, 0.03], (0.0, 1.0))
    assert rate.low == 0.0 and rate.high == pytest.approx(0.01 + 0.01 * 4.302653)
    single = over_seeds([5.0])
    assert math.isnan(single.low) and single.text() == "5.0"


def test_paired_compares_run_by_run_with_wilcoxon():
    a = {(0, 0): 3.0, (0, 1): 5.0, (1, 0): 4.0, (1, 1): 9.0, (2, 0): 1.0}
    b = {(0, 0): 1.0, (0, 1): 4.0, (1, 0): 4.5, (1, 1): 5.0, (2, 0): 0.0, (3, 0): 7.0}
    c = paired(a, b)
    # Pairs (0,0)..(2,0): differences 2, 1, -0.5, 4, 1; (3, 0) has no partner.
    assert c.pairs == 5 and c.wins == 4 and c.losses == 1
    assert c.difference == pytest.approx(7.5 / 5)
    # Ranks of |d| = 2, 1, 0.5, 4, 1: 4, 2.5, 1, 5, 2.5; W- = 1, exact two-sided p = 4/32.
    assert c.p == pytest.approx(0.125)
    assert not c.significant
    assert paired(a, a).p == 1.0


def test_count_gives_the_exact_interval_of_a_rate():
    never = count([False] * 1500)
    # Clopper-Pearson upper bound with k = 0: 1 - 0.025 ** (1 / n).
    assert (never.k, never.n, never.low) == (0, 1500, 0.0)
    assert never.high == pytest.approx(1 - 0.025 ** (1 / 1500))
    assert never.text() == "0 of 1500 episodes (rate ≤ 0.25 %)"
    some = count([True] * 3 + [False] * 97)
    assert some.rate == 0.03
    assert some.low == pytest.approx(0.00623, abs=1e-5)
    assert some.high == pytest.approx(0.08518, abs=1e-5)


def _run(label, run, returns, evaluation):
    episodes = [
        {
            "algorithm": label,
            "run": run,
            "episode": i,
            "return": r,
            "steps": 10,
            "feedback_good": 1,
            "feedback_bad": 0,
            "advice_up": i,
            "refused": 5,
            "action_changes": 2,
            "success": None,
        }
        for i, r in enumerate(returns)
    ]
    rows = [{"return": r, "truncated": t, "success": None} for r, t in evaluation]
    return RunResult(label, run, episodes, rows)


def test_a_run_is_reduced_to_its_numbers_by_hand():
    result = _run("A", 0, [-10.0, 0.0, 20.0, 30.0], [(41.0, False), (-200.0, True)])
    numbers = run_numbers(
        result,
        {"last 2": (-2, None)},
        {"chest": lambda row: row["return"] > 30, "no goal": lambda row: row["truncated"]},
    )
    assert numbers == {
        "train": 10.0,
        "interactions": 1 + 1.5,  # one feedback and i advice per episode; refusals do not count
        "flicker": 0.2,
        "train last 2": 25.0,
        "eval": -79.5,
        "eval episodes": 2.0,
        "eval chest": 1.0,
        "eval no goal": 1.0,
    }


def test_evidence_groups_runs_by_seed_and_finds_the_crossing_of_the_mean_curve():
    from simulation.evidence import Crossing

    results = {
        0: [_run("A", 1, [0, 0, 40], [(41.0, False)]), _run("A", 0, [0, 40, 40], [(9.0, False)])],
        1: [_run("A", 0, [0, 0, 0], [(9.0, False)])],
    }
    evidence = Evidence.from_results(results, crossings={"chest": Crossing(30.0)})
    assert [r["eval"] for r in evidence.runs["A"][0]] == [9.0, 41.0]  # in run order
    # Seed 0's mean curve is 0, 20, 40: it first exceeds 30 at episode 3; seed 1's never does.
    assert evidence.crossing("A", "chest") == [3, None]
    assert evidence.per_seed("A", "eval") == [25.0, 9.0]
    assert Evidence.from_json(evidence.to_json()) == evidence
    assert first_episode_above([-200.0] * 3 + [-100.0] * 3, -150.0, window=2) == 4
