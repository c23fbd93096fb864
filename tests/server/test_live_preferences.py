"""Preference queries and COACH in the live study: a simulated page over a real socket."""

from __future__ import annotations

import asyncio

import numpy as np
from sqlalchemy import select

from agents.agent import FusionAgent
from agents.preferences.learner import preference_learner
from server.admin.replay_queries import episode_queries
from server.db.models import Checkpoint, PreferenceQuery
from server.live.agent_host import AgentHost
from server.live.condition import LiveCondition
from server.live.sim_client import Network, OracleBehaviour, SimulatedPage
from server.live.sim_preferences import PreferenceOracle
from server.live.worker_api import RunSpec
from tests.server.conftest import add_study, fast_condition, join_training
from tests.server.test_live import run_rows


def final_agent(db, run_id):
    with db.sessions() as session:
        data = session.scalar(
            select(Checkpoint.agent).where(Checkpoint.run_id == run_id, Checkpoint.kind == "run")
        )
    return FusionAgent.load(data)


def test_a_page_answers_preference_queries_with_the_oracle_and_the_reward_model_learns(
    live_server,
):
    condition = fast_condition(
        name="Preferences",
        algorithm="preference",
        interaction="preference",
        hyperparameters={},
        episodes_per_run=2,
        runs=2,
        step_wait_ms=5,
        preferences={"every": 1, "queries": 3, "clip_steps": 10, "selection": "random"},
    )
    add_study(live_server.db, "prefs", condition)
    token = join_training(live_server.url, "prefs")
    oracle = PreferenceOracle("mountain_car")

    async def scenario():
        page = SimulatedPage(live_server.ws_url, token, Network(delay=0.003), seed=3)
        await page.open()
        welcome = await page.wait_type("welcome")
        assert "preference" in welcome["kinds"]
        query = await page.wait_type("query", timeout=60)
        assert query["when"] == "between" and query["step_wait_ms"] == 5
        for side in ("left", "right"):
            clip = query[side]
            # One frame per step the page was sent, and the frame after the last step.
            assert len(clip["frames"]) in (
                clip["last"] - clip["first"] + 1,
                clip["last"] - clip["first"] + 2,
            )
            assert all(seq in page.headers for seq in clip["frames"])
            assert all(
                page.headers[s]["step"] == clip["first"] + i for i, s in enumerate(clip["frames"])
            )
        # A page that lost the clips' frames has them sent again, once.
        page.send({"type": "frames", "query": query["id"]})
        page.send({"type": "frames", "query": query["id"]})
        page.send({"type": "frames", "query": 10_000})
        await page.wait_for(lambda m: m.get("code") == "unknown_query")
        wanted = list(dict.fromkeys(query["left"]["frames"] + query["right"]["frames"]))
        for _ in range(500):  # the frames may come after the refusal
            if len(page.clip_frames.get(query["id"], [])) >= len(wanted):
                break
            await asyncio.sleep(0.01)
        assert page.clip_frames[query["id"]] == wanted
        first = page.answer(query["id"], oracle.answer(page, query))
        twice = page.answer(query["id"], "left")
        never = page.answer(10_000, "right")
        await page.wait_for(lambda m: m.get("ref") == never)
        # The later queries are answered as they come (as a pilot participant answers them).
        page.answerer, page.answer_after = oracle.answer, 0.05
        await page.wait_type("training_end", timeout=120)
        answered = set(page.answers) - {twice, never}
        await page.close()
        return page, answered, first, twice, never

    page, answered, first, twice, never = asyncio.run(scenario())
    refusals = {m["ref"]: m["code"] for m in page.messages if m["type"] == "error" and m["ref"]}
    assert refusals == {twice: "answered", never: "unknown_query"}
    unreferenced = [m["code"] for m in page.messages if m["type"] == "error" and not m["ref"]]
    assert unreferenced == ["duplicate", "unknown_query"]
    acked = {m["id"] for m in page.messages if m["type"] == "ack" and m["kind"] == "answer"}
    assert acked == answered
    runs, episodes, _, _ = run_rows(live_server.db, token)
    with live_server.db.sessions() as session:
        rows = list(
            session.scalars(
                select(PreferenceQuery)
                .where(PreferenceQuery.run_id.in_([r.id for r in runs]))
                .order_by(PreferenceQuery.run_id, PreferenceQuery.query)
            )
        )
    asked = [m for m in page.messages if m["type"] == "query"]
    assert [r.query for r in rows] == [m["id"] for m in asked]
    stored = {r.client_id: r for r in rows if r.answer is not None}
    assert set(stored) == answered
    for row in stored.values():
        assert row.answer in ("left", "right", "equal")
        assert row.t_received >= row.t_server - 0.1 and row.response_s >= 0
        assert row.left_last - row.left_first + 1 == 10 and len(row.left_frames) >= 10
    # The replay of the episode after which the first query was asked lists it with its answer.
    first_row = next(r for r in rows if r.query == asked[0]["id"])
    with live_server.db.sessions() as session:
        replayed = episode_queries(session, first_row.episode_id, 0.0)
    mine = next(q for q in replayed if q["query"] == first_row.query)
    assert mine["asked_after"] and mine["answer"] == first_row.answer
    assert mine["left"]["first"] == first_row.left_first
    assert len(runs) == 2 and {r.run_id for r in stored.values()} == {runs[0].id, runs[1].id}
    # The reward model learned from the answers: the final checkpoint of each run holds its
    # answers, and r̂ is not the untrained zero any more.
    model = preference_learner(final_agent(live_server.db, runs[1].id)).model
    learned = [c for c in model.comparisons if c.answer.value != "cant_tell"]
    assert len(learned) == sum(r.run_id == runs[1].id for r in stored.values())
    phis = np.stack([c.query.left.phis[0] for c in learned])
    actions = np.array([int(c.query.left.actions[0]) for c in learned])
    assert np.ptp(model.predict(phis, actions)) > 0


def test_an_answer_in_a_condition_without_preferences_is_refused_and_coach_trains_from_feedback(
    live_server,
):
    condition = fast_condition(
        name="COACH",
        algorithm="coach",
        interaction="feedback",
        hyperparameters={},
        episodes_per_run=2,
        step_wait_ms=5,
    )
    add_study(live_server.db, "coach", condition)
    token = join_training(live_server.url, "coach")

    async def scenario():
        behaviour = OracleBehaviour("mountain_car", ("feedback",), 0.5, seed=2)
        page = SimulatedPage(live_server.ws_url, token, Network(delay=0.003), behaviour, seed=2)
        await page.open()
        await page.wait_paint(lambda p: p.step >= 5)
        wrong = page.answer(0, "left")
        await page.wait_type("training_end", timeout=120)
        await page.close()
        return page, wrong

    page, wrong = asyncio.run(scenario())
    refusals = {m["ref"]: m["code"] for m in page.messages if m["type"] == "error"}
    assert refusals.get(wrong) == "wrong_kind"
    runs, _, _, events = run_rows(live_server.db, token)
    accepted = [e for e in events if e.accepted and e.kind == "feedback"]
    assert accepted and all(e.credited for e in accepted)
    coach = final_agent(live_server.db, runs[0].id).channels["f"].learner
    assert np.abs(coach.model.theta).sum() > 0  # the actor moved from its zero start


def test_a_resumed_run_numbers_its_queries_on_and_keeps_its_budget():
    condition = LiveCondition.of(
        "mountain_car",
        "preference",
        "preference",
        hyperparameters={"preferences": {"budget": 5, "clip_steps": 5}},
    )
    host = AgentHost(RunSpec(condition, seed=1, episodes=3, queries_asked=3))
    assert host.queries.budget_left == 2
    host.start(seed=1, t=0.0, t_show=0.0, index=4)
    for k in range(10):
        host.advance([], 0.1 * (k + 1), 0.1 * (k + 1))
    host.abort("reset")
    assert [q["id"] for q in host.ask()] == [3]
    assert host.answer(3, "left").accepted
    assert host.answer(3, "left").refusal == "answered"
    assert host.answer(0, "left").refusal == "unknown_query"
