"""The results page and API against a direct computation with scipy on the database's numbers."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy import stats
from sqlalchemy import JSON, text

from server.analysis.stats import confidence_band, first_last_sums, paired_wilcoxon
from server.db.models import Evaluation, TrainingRun
from tests.admin.seed import EPISODES, seed_study


@pytest.fixture
def seeded(app, admin_client):
    seed_study(app.state.db)
    return admin_client


def run_returns(db, condition_name):
    """{(participant, try): returns by episode} straight from SQL, early runs filled by hand."""
    rows = db.call(
        lambda s: s.execute(
            text(
                "SELECT r.participant_id, r.number, e.ret, r.id FROM episode e "
                "JOIN training_run r ON r.id = e.run_id JOIN condition c ON c.id = r.condition_id "
                "WHERE c.name = :name AND e.counted ORDER BY r.id, e.number"
            ),
            {"name": condition_name},
        ).all()
    )
    evaluations = dict(
        db.call(
            lambda s: s.execute(
                text("SELECT run_id, returns FROM evaluation").columns(returns=JSON)
            ).all()
        )
    )
    runs = {}
    for participant, number, ret, run_id in rows:
        runs.setdefault((participant, number, run_id), []).append(ret)
    filled = {}
    for (participant, number, run_id), returns in runs.items():
        if len(returns) < EPISODES:
            mean = float(np.mean(evaluations[run_id]))
            returns = returns + [mean] * (EPISODES - len(returns))
        filled[(participant, number)] = returns
    return filled


def run_interactions(db, condition_name):
    """{(participant, try): accepted interactions per episode} straight from SQL."""
    rows = db.call(
        lambda s: s.execute(
            text(
                "SELECT r.participant_id, r.number, e.number, "
                "(SELECT count(*) FROM interaction i WHERE i.episode_id = e.id AND i.accepted) "
                "FROM episode e JOIN training_run r ON r.id = e.run_id "
                "JOIN condition c ON c.id = r.condition_id WHERE c.name = :name "
                "ORDER BY r.id, e.number"
            ),
            {"name": condition_name},
        ).all()
    )
    runs = {}
    for participant, number, _episode, count in rows:
        runs.setdefault((participant, number), []).append(count)
    return runs


def test_p_values_match_scipy_on_the_database(app, seeded):
    db = app.state.db
    advice, tamer = run_returns(db, "Advice"), run_returns(db, "TAMER")
    keys = sorted(advice)
    expected_return = stats.wilcoxon([sum(advice[k]) for k in keys], [sum(tamer[k]) for k in keys])
    ia, it = run_interactions(db, "Advice"), run_interactions(db, "TAMER")
    expected_interactions = stats.wilcoxon([sum(ia[k]) for k in keys], [sum(it[k]) for k in keys])
    first = [sum(v[:2]) for v in ia.values()]
    last = [sum(v[-2:]) for v in ia.values()]
    expected_first_last = stats.wilcoxon(first, last)

    api = seeded.get("/api/admin/studies/results/results").json()
    between = {t["metric"]: t for t in api["between_conditions"]}
    assert between["training_return"]["n"] == 15
    assert between["training_return"]["p_value"] == pytest.approx(expected_return.pvalue, abs=1e-12)
    assert between["interactions"]["p_value"] == pytest.approx(
        expected_interactions.pvalue, abs=1e-12
    )
    advice_test = next(t for t in api["first_vs_last"] if t["condition"] == "Advice")
    assert advice_test["n"] == 15
    assert advice_test["p_value"] == pytest.approx(expected_first_last.pvalue, abs=1e-12)
    tamer_test = next(t for t in api["first_vs_last"] if t["condition"] == "TAMER")
    assert tamer_test["n"] == 14, "the run finished after two episodes has no last two of its own"

    page = seeded.get("/admin/studies/results/results")
    assert page.status_code == 200
    for p in (expected_return.pvalue, expected_interactions.pvalue, expected_first_last.pvalue):
        assert f"{p:.5f}" in page.text
    assert page.text.count("<svg") == 3


def test_significance_level_is_configurable(seeded):
    strict = seeded.get("/api/admin/studies/results/results").json()
    assert strict["significance_level"] == 0.01
    test = next(t for t in strict["between_conditions"] if t["metric"] == "training_return")
    assert 0.01 < test["p_value"] < 0.05 and not test["significant"]
    loose = seeded.get("/api/admin/studies/results/results?alpha=0.05").json()
    assert next(t for t in loose["between_conditions"] if t["metric"] == "training_return")[
        "significant"
    ]


def test_learning_curve_band_at_the_chosen_confidence(app, seeded):
    tamer = run_returns(app.state.db, "TAMER")
    third = [v[2] for v in tamer.values()]
    low, high = stats.t.interval(0.8, len(third) - 1, loc=np.mean(third), scale=stats.sem(third))
    result = seeded.get("/api/admin/studies/results/results?level=0.8").json()
    curve = result["conditions"][1]["curve"]
    assert curve["mean"][2] == pytest.approx(np.mean(third))
    assert (curve["low"][2], curve["high"][2]) == pytest.approx((low, high))
    wider = seeded.get("/api/admin/studies/results/results?level=0.95").json()
    assert wider["conditions"][1]["curve"]["low"][2] < curve["low"][2]


def test_run_finished_early_is_filled_with_its_evaluation_mean_or_left_out(app, seeded):
    condition = seeded.get("/api/admin/studies/results/results").json()["conditions"][1]
    assert condition["runs_finished_early"] == 1 and condition["runs_filled"] == 1
    assert condition["curve"]["n"] == [15] * EPISODES
    assert condition["evaluation"]["mean_return"] == -115.0
    assert condition["evaluation"]["success_rate"] == 0.75
    app.state.db.call(lambda s: s.execute(text("DELETE FROM evaluation")))
    condition = seeded.get("/api/admin/studies/results/results").json()["conditions"][1]
    assert len(condition["runs_left_out"]) == 1 and condition["curve"]["n"] == [14] * EPISODES


def test_interactions_by_kind_and_duration(app, seeded):
    result = seeded.get("/api/admin/studies/results/results").json()
    advice, tamer = result["conditions"]
    assert set(advice["interactions_per_episode"]) == {"advice:left", "advice:none", "advice:right"}
    assert set(tamer["interactions_per_episode"]) == {"good", "bad"}
    per_episode = [np.mean([v[0] for v in run_interactions(app.state.db, "Advice").values()])]
    first = sum(series[0] for series in advice["interactions_per_episode"].values())
    assert first == pytest.approx(per_episode[0]), "refused events are not counted"
    # Run durations are 60 s + 10 s for TAMER + the try number: means 62 s and 72 s.
    assert advice["mean_duration_s"] == 62.0 and tamer["mean_duration_s"] == 72.0


def test_questionnaire_summary(seeded):
    result = seeded.get("/api/admin/studies/results/results").json()
    final = next(q for q in result["questionnaires"] if q["questionnaire"] == "final")
    assert final["questions"]["better"] == {"advice": 4, "feedback": 1}


def test_charts_are_svg(seeded):
    for name in ("curves", "interactions", "evaluation"):
        response = seeded.get(f"/admin/studies/results/charts/{name}.svg")
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("image/svg+xml")
        assert response.text.startswith("<svg")
    assert seeded.get("/admin/studies/results/charts/pie.svg").status_code == 404
    assert seeded.get("/api/admin/studies/nothing/results").status_code == 404


def test_statistics_by_hand():
    band = confidence_band([[1.0, 2.0], [3.0]], 0.8)
    # Two values 1 and 3: mean 2, sd sqrt(2), sem 1, t(0.9, 1 dof) = 3.0777.
    assert band.mean == [2.0, 2.0] and band.n == [2, 1]
    assert band.low[0] == pytest.approx(2 - 3.0776835) and band.low[1] is None
    assert first_last_sums([5, 4, 3, 2, 1]) == (9.0, 3.0)
    assert first_last_sums([5, 4, 3]) is None
    assert paired_wilcoxon([1, 2], [1, 2]).p_value is None


def evaluate_every_run(db, successes=(True, False)):
    """A done evaluation of every run without one: returns -150 + run id and -100 - 2 × try."""

    def add(session):
        evaluated = {e.run_id for e in session.query(Evaluation)}
        for run in session.query(TrainingRun).order_by(TrainingRun.id):
            if run.id not in evaluated:
                session.add(
                    Evaluation(
                        run_id=run.id,
                        model="fused",
                        episodes=2,
                        status="done",
                        returns=[-150.0 + run.id, -100.0 - 2 * run.number],
                        successes=list(successes),
                    )
                )

    db.call(add)


def test_final_behaviour_is_tested_on_each_runs_evaluation_mean(app, seeded):
    db = app.state.db
    evaluate_every_run(db)
    means = dict(
        db.call(
            lambda s: s.execute(
                text(
                    "SELECT r.participant_id || '-' || r.number || '-' || c.name, v.returns "
                    "FROM evaluation v JOIN training_run r ON r.id = v.run_id "
                    "JOIN condition c ON c.id = r.condition_id"
                ).columns(returns=JSON)
            ).all()
        )
    )
    keys = sorted({k.rsplit("-", 1)[0] for k in means})
    advice = [float(np.mean(means[f"{k}-Advice"])) for k in keys]
    tamer = [float(np.mean(means[f"{k}-TAMER"])) for k in keys]
    expected = stats.wilcoxon(advice, tamer)
    result = seeded.get("/api/admin/studies/results/results").json()
    test = next(t for t in result["between_conditions"] if t["metric"] == "evaluation_return")
    assert test["n"] == 15
    assert test["p_value"] == pytest.approx(expected.pvalue, abs=1e-12)
    assert test["mean_x"] == pytest.approx(np.mean(advice))
    # The early TAMER run's evaluation (-115, 3 of 4 successes) is among the 15 others.
    tamer_evaluation = result["conditions"][1]["evaluation"]
    assert tamer_evaluation["success_rate"] == pytest.approx((14 * 1 + 3) / (14 * 2 + 4))
    assert tamer_evaluation["models"] == ["fused", "q"], "the seed's evaluation is of Q"


def test_an_env_without_success_gives_no_success_rate(app, seeded):
    app.state.db.call(lambda s: s.execute(text("DELETE FROM evaluation")))
    evaluate_every_run(app.state.db, successes=(None, None))
    result = seeded.get("/api/admin/studies/results/results").json()
    assert [c["evaluation"]["success_rate"] for c in result["conditions"]] == [None, None]
    assert [c["evaluation"]["runs"] for c in result["conditions"]] == [15, 15]


def test_evaluation_progress_on_the_page_and_a_retry_of_the_failed(app, seeded):
    db = app.state.db

    def queue(session):
        runs = session.query(TrainingRun).order_by(TrainingRun.id).limit(4).all()
        for run, (status, returns) in zip(
            runs,
            [
                ("pending", []),
                ("running", [1.0, 2.0, 3.0]),
                ("failed", [4.0]),
                ("done", [5.0] * 10),
            ],
            strict=True,
        ):
            session.add(
                Evaluation(
                    run_id=run.id,
                    episodes=10,
                    status=status,
                    returns=returns,
                    successes=[True] * len(returns),
                    error="the evaluation process stopped" if status == "failed" else None,
                )
            )

    db.call(queue)
    progress = seeded.get("/api/admin/studies/results/evaluations").json()
    # The seed's own evaluation (done, 4 episodes) counts too.
    assert {k: progress[k] for k in ("pending", "running", "done", "failed", "total")} == {
        "pending": 1,
        "running": 1,
        "done": 2,
        "failed": 1,
        "total": 5,
    }
    assert (progress["episodes_done"], progress["episodes_total"]) == (3 + 1 + 10 + 4, 44)
    assert not progress["finished"]
    assert seeded.get("/api/admin/studies/results/results").json()["evaluations"] == progress
    page = seeded.get("/admin/studies/results/results").text
    assert '<progress id="evaluation-progress" value="18" max="44">' in page
    assert 'data-pending="1" data-running="1" data-done="2" data-failed="1"' in page
    assert "the evaluation process stopped" in page
    assert seeded.get("/api/admin/studies/missing/evaluations").status_code == 404
    retried = seeded.post(
        "/admin/studies/results/evaluations/retry",
        data={"csrf_token": seeded.csrf},
        follow_redirects=False,
    )
    assert retried.status_code == 303
    assert retried.headers["location"] == "/admin/studies/results/results"
    after = seeded.get("/api/admin/studies/results/evaluations").json()
    assert (after["pending"], after["failed"], after["failures"]) == (2, 0, [])


def test_charts_are_the_same_bytes_with_integer_episodes_and_conditions_told_apart():
    import re

    from server.analysis.charts import interactions, learning_curves

    same = {"mean": [-200.0, -150.0, -120.0], "low": [-210.0, -160.0, -125.0],
            "high": [-190.0, -140.0, -115.0]}  # fmt: skip
    results = {
        "confidence_level": 0.95,
        "conditions": [
            {"name": name, "curve": same, "interactions_per_episode": {"feedback": [3, 2, 1]}}
            for name in ("Advice AB", "Advice CS")
        ],
    }
    for chart in (learning_curves, interactions):
        drawn = chart(results)
        assert drawn == chart(results)
        ticks = re.findall(r'<g id="xtick_\d+">.*?<!-- (.*?) -->', drawn, flags=re.S)
        assert ticks == ["1", "2", "3"]
    curves = learning_curves(results)
    # The two coinciding curves: one solid with circles, one dashed with squares.
    assert "stroke-dasharray" in curves
    assert len(set(re.findall(r'<path id="(m[0-9a-f]+)"', curves))) >= 2  # two marker shapes


def test_the_page_names_a_mean_per_episode_and_a_sum_per_run_apart(app, seeded):
    db = app.state.db
    returns, interactions = run_returns(db, "Advice"), run_interactions(db, "Advice")
    per_episode = float(np.mean([x for v in returns.values() for x in v]))
    per_run = float(np.mean([sum(v) for v in returns.values()]))
    interactions_per_episode = float(np.mean([x for v in interactions.values() for x in v]))
    interactions_per_run = float(np.mean([sum(v) for v in interactions.values()]))
    assert per_run == pytest.approx(EPISODES * per_episode) and per_run != per_episode

    page = seeded.get("/admin/studies/results/results").text
    header = re.search(r'<table id="conditions">.*?</thead>', page, flags=re.S).group(0)
    assert "Mean return per episode" in header and "Mean interactions per episode" in header
    assert "training return" not in page.lower()
    advice = re.search(r"<tr><td>Advice</td>.*?</tr>", page, flags=re.S).group(0)
    shown = re.search(r'mean-return-per-episode" data-value="([^"]+)">([^<]+)<', advice)
    assert float(shown.group(1)) == pytest.approx(per_episode)
    assert shown.group(2) == f"{per_episode:.1f}"
    shown = re.search(r'mean-interactions-per-episode" data-value="([^"]+)">([^<]+)<', advice)
    assert float(shown.group(1)) == pytest.approx(interactions_per_episode)

    def between(metric: str) -> tuple[str, float, str]:
        row = re.search(rf'data-metric="{metric}">.*?</tr>', page, flags=re.S).group(0)
        label = re.search(r'<td class="metric">([^<]+)</td>', row).group(1)
        mean_a = re.search(r'mean-a" data-value="([^"]+)">([^<]+)<', row)
        return label, float(mean_a.group(1)), mean_a.group(2)

    label, value, text_shown = between("training_return")
    assert label == "return per run (sum over its episodes)"
    assert value == pytest.approx(per_run) and text_shown == f"{per_run:.1f}"
    label, value, _ = between("interactions")
    assert label == "interactions per run (sum over its episodes)"
    assert value == pytest.approx(interactions_per_run)


def test_the_charts_axes_say_what_they_average(seeded):
    curves = seeded.get("/admin/studies/results/charts/curves.svg").text
    assert "return per episode (mean over runs)" in curves
    counts = seeded.get("/admin/studies/results/charts/interactions.svg").text
    assert "interactions per episode (mean over runs)" in counts
