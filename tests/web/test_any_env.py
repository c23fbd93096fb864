"""Gymnasium envs Coachable has no code of its own for, in one study, in real Chromium: a
MiniGrid condition and a Mountain Car Continuous condition (its throttle cut into three
actions), advised with keys. The page names the planned action and lights its button (these
envs draw no overlay); every step, advice and frame is stored; the researcher's live view
follows the MiniGrid episode, and both episodes replay from their seeds and actions.

Screenshots: ``artifacts/screenshots/any-env-*``.
"""

from __future__ import annotations

import io
import re
import time
from typing import Any

import httpx
from PIL import Image
from sqlalchemy import select

from envs import resolve_env
from server.admin.accounts import create_admin
from server.admin.deps import COOKIE
from server.db.models import Condition, Episode, Interaction, Step, TrainingRun
from server.export.tables import study_tables
from server.i18n import t
from server.studies.service import get_study
from tests.admin.conftest import log_in
from tests.server.conftest import add_study, fast_condition, join_training
from tests.web.browsing import TIMEOUT, Flow, new_tab

SLUG = "web-any-env"
MINIGRID = "minigrid:MiniGrid-DoorKey-5x5-v0"
THROTTLE = {"discretize": 3, "dimensions": ["throttle"], "max_steps": 1000}
WAIT_S = 90.0
"""Seconds a condition may take on a busy machine."""


def cookie(page: Any, url: str, token: str) -> None:
    page.context.add_cookies(
        [{"name": f"coachable-{SLUG}", "value": token, "url": f"{url}/s/{SLUG}"}]
    )


def planned_and_lit(page: Any) -> tuple[str, list[str]]:
    """The planned action as the page names it, and the labels of the lit advice buttons."""
    page.get_by_test_id("planned").wait_for(state="visible", timeout=TIMEOUT)
    # Read at once: the plan changes with every step.
    return page.evaluate(
        """() => [document.getElementById("planned").textContent,
                  [...document.querySelectorAll(".row.advice button.lit span")]
                    .map((span) => span.textContent)]"""
    )


def advise(page: Any, keys: list[str]) -> None:
    """Press each advice key while the episode runs, each answered by its acknowledgement."""
    for key in keys:
        page.keyboard.press(key)
        page.locator("#sent").filter(has_text=t("en", "training.sent_advice", action="")).wait_for(
            timeout=TIMEOUT
        )
        page.evaluate("() => { document.getElementById('sent').textContent = ''; }")


def watch_live(browser: Any, url: str, participant_id: int, admin: str) -> dict[str, Any]:
    """The researcher's live view of the participant: its canvas and a step that moves."""
    context = browser.new_context()
    context.add_cookies([{"name": COOKIE, "value": admin, "url": url}])
    view = context.new_page()
    view.set_default_timeout(WAIT_S * 1000)
    try:
        view.goto(f"{url}/admin/live/{participant_id}")
        step = view.get_by_test_id("hud-step")
        step.filter(has_text=re.compile(r"\d")).wait_for()
        first, deadline = step.inner_text(), time.monotonic() + WAIT_S
        while step.inner_text() == first:
            assert time.monotonic() < deadline, "the live view's step did not move"
            view.wait_for_timeout(50)
        return {
            "canvas": view.locator("#canvas").evaluate("c => [c.width, c.height]"),
            "planned": view.locator("#hud-planned").inner_text(),
        }
    finally:
        context.close()


def recorded(db: Any) -> dict[str, Any]:
    """Per condition: its runs' episodes, steps and interactions as stored."""

    def load(session: Any) -> dict[str, Any]:
        study = get_study(session, SLUG)
        found = {}
        for c in session.scalars(select(Condition).where(Condition.study_id == study.id)):
            run = session.scalar(select(TrainingRun).where(TrainingRun.condition_id == c.id))
            episodes = session.scalars(select(Episode).where(Episode.run_id == run.id)).all()
            ids = [e.id for e in episodes]
            steps = session.scalars(
                select(Step).where(Step.episode_id.in_(ids)).order_by(Step.id)
            ).all()
            interactions = session.scalars(
                select(Interaction).where(Interaction.run_id == run.id)
            ).all()
            found[c.env] = {
                "episodes": [(e.id, e.steps, e.outcome) for e in episodes],
                "steps": [(s.episode_id, s.index, s.frame_seq, len(s.observation)) for s in steps],
                "advice": [(i.kind, i.action, i.accepted, i.frame_seq) for i in interactions],
            }
        return found

    return db.call(load)


def test_a_participant_advises_minigrid_and_a_discretised_mountain_car(
    web_server: Any, browser: Any
) -> None:
    add_study(
        web_server.db,
        SLUG,
        fast_condition(
            name="DoorKey",
            env=MINIGRID,
            env_study={"step_wait_ms": 80, "max_steps": 1000},
            step_wait_ms=None,
            episodes_per_run=1,
        ),
        fast_condition(
            name="Throttle",
            env="MountainCarContinuous-v0",
            env_study={**THROTTLE, "step_wait_ms": 60},
            step_wait_ms=None,
            episodes_per_run=1,
        ),
    )
    web_server.db.call(create_admin, "researcher", "correct horse battery")
    token = join_training(web_server.url, SLUG)
    page = new_tab(browser, "en")
    flow = Flow(page, "en", prefix="any-env")
    cookie(page, web_server.url, token)
    with httpx.Client(base_url=web_server.url, timeout=30) as client:
        assert log_in(client).status_code == 303
        admin = client.cookies[COOKIE]
        page.goto(f"{web_server.url}/s/{SLUG}")
        flow.episode_running()

        # MiniGrid: no overlay of its own, so the page names the plan and lights its button.
        named, lit = planned_and_lit(page)
        assert len(lit) == 1 and named == t("en", "training.planned", action=lit[0])
        flow.shot("minigrid")
        rows = client.get("/api/admin/live").json()["participants"]
        (row,) = [r for r in rows if r["condition"] == "DoorKey"]
        assert row["env"] == MINIGRID
        live = watch_live(browser, web_server.url, row["participant_id"], admin)
        assert live["canvas"] == [160, 160]  # MiniGrid's frames, 5 cells of 32 px
        advise(page, ["ArrowLeft", "ArrowUp"])
        page.get_by_test_id("reset").click()  # ends the run's one episode

        flow.heading(t("en", "impression.title"), timeout=WAIT_S * 1000)
        flow.submit()
        flow.heading(t("en", "instructions.title"))
        title = resolve_env("MountainCarContinuous-v0", None, THROTTLE).study.title["en"]
        assert t("en", "instructions.any_env.task", env=title) in page.inner_text("main")
        flow.submit()

        # Mountain Car Continuous: advice among the three throttles, by the arrow keys.
        flow.episode_running()
        named, lit = planned_and_lit(page)
        assert len(lit) == 1 and lit[0] in ("throttle −1.0", "throttle 0.0", "throttle +1.0")
        flow.shot("throttle")
        advise(page, ["1", "3"])
        page.get_by_test_id("reset").click()
        flow.heading(t("en", "impression.title"), timeout=WAIT_S * 1000)
        page.context.close()

        data = recorded(web_server.db)
        for env, n_observation in ((MINIGRID, 151), ("MountainCarContinuous-v0", 2)):
            found = data[env]
            ((episode_id, n_steps, outcome),) = found["episodes"]
            assert outcome == "reset" and n_steps > 0
            # Every step is stored with its observation and the frame that showed it.
            assert [s[1] for s in found["steps"]] == list(range(n_steps))
            assert all(seq is not None and n == n_observation for _, _, seq, n in found["steps"])
            advice = [a for a in found["advice"] if a[0] == "advice"]
            assert len(advice) == 2 and all(a[2] and a[3] is not None for a in advice)

            # The replay re-executes the episode from its seed and actions: every frame.
            timeline = client.get(f"/api/admin/episodes/{episode_id}/timeline").json()
            assert timeline["exact"] and timeline["checked"]
            assert timeline["frames"]["playable"] == timeline["frames"]["count"] == n_steps + 1
            last = client.get(f"/api/admin/episodes/{episode_id}/frames/{n_steps}.png")
            size = Image.open(io.BytesIO(last.content)).size
            assert size == ((160, 160) if env == MINIGRID else (600, 400))

    # The export maps each throttle action back to the value the env was given.
    tables = web_server.db.call(lambda s: study_tables(s, get_study(s, SLUG)))
    conditions = {c["id"]: c for c in tables["conditions"]}
    throttle = [
        (a["action"], a["continuous"])
        for a in tables["condition_actions"]
        if conditions[a["condition_id"]]["env"] == "MountainCarContinuous-v0"
    ]
    assert throttle == [(0, [-1.0]), (1, [0.0]), (2, [1.0])]
