"""A pilot participant trains at the study's pilot speed; everyone else at the study's pace."""

from __future__ import annotations

import asyncio

from sqlalchemy import update

from server.db.models import Participant, Study
from server.live.sim_client import SimulatedPage
from server.participants.service import token_hash
from tests.server.conftest import add_study, fast_condition, join_training
from tests.server.test_live import run_rows

SPEED = 4.0


def test_a_pilot_trains_at_the_pilot_speed_and_a_participant_at_the_studys_pace(live_server):
    add_study(live_server.db, "paced", fast_condition(step_wait_ms=200, episodes_per_run=1))
    pilot, person = join_training(live_server.url, "paced"), join_training(live_server.url, "paced")

    def mark(session):
        session.execute(update(Study).where(Study.slug == "paced").values(pilot_speed=SPEED))
        session.execute(
            update(Participant)
            .where(Participant.token_hash == token_hash(pilot))
            .values(pilot=True)
        )

    live_server.db.call(mark)

    async def welcome_after_steps(token: str) -> dict:
        page = SimulatedPage(live_server.ws_url, token)
        await page.open()
        welcome = await page.wait_type("welcome")
        await page.wait_paint(lambda p: p.step >= 6, timeout=60)
        await page.close()
        await asyncio.sleep(1.0)  # the step writer's next batch
        return welcome

    async def both() -> list[dict]:
        pages = asyncio.gather(welcome_after_steps(pilot), welcome_after_steps(person))
        return await asyncio.wait_for(pages, timeout=120)

    pilot_welcome, person_welcome = asyncio.run(both())
    assert pilot_welcome["step_wait_ms"] == 50 and person_welcome["step_wait_ms"] == 200
    assert pilot_welcome["playout_max_ms"] == 50 and person_welcome["playout_max_ms"] == 200
    # The steps stored were executed at those paces (the scheduler keeps absolute deadlines).
    for token, wait in ((pilot, 0.05), (person, 0.2)):
        runs, episodes, steps, _ = run_rows(live_server.db, token)
        (episode,) = episodes[runs[0].id]
        due = [s.t_due for s in steps[episode.id]][:6]
        gaps = [b - a for a, b in zip(due, due[1:], strict=False)]
        # A deadline missed on a loaded machine moves the schedule later, never earlier.
        assert gaps and all(g > wait - 1e-6 for g in gaps), gaps
        assert sum(abs(g - wait) < 1e-6 for g in gaps) >= len(gaps) - 2, gaps
