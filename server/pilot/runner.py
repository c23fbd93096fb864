"""Simulated participants taking a study through its real flow, over HTTP and the WebSocket.

Each one joins through the study's API as a page does, is marked as a pilot in the database,
gives consent, answers every form with plausible values (``answers.py``; the form is read from
the database, as the server renders it), and trains at the live socket with a simulated
teacher (``teachers.py``): a familiarization is ended with "I have understood" after a few
steps, every training run is played to its end. The server sees participants like any other,
except for the ``pilot`` mark, which makes it train them at the study's ``pilot_speed``.
"""

from __future__ import annotations

import asyncio
import logging
import random
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

import httpx

from envs.teachers.preference_teachers import POTENTIALS
from server.live.sim_client import Network, Paint, SimulatedPage
from server.live.sim_preferences import PreferenceOracle
from server.participants.check_client import check_url, take_check
from server.pilot.answers import plausible_answers
from server.pilot.service import form_of_page, mark_pilot, training_teaching
from server.pilot.teachers import make_behaviour

log = logging.getLogger(__name__)

FAMILIARIZATION_STEPS = 20
"""Steps a pilot watches the familiarization before "I have understood"."""
RECONNECTS = 3
"""Times a pilot's page reconnects after losing its socket before the pilot fails."""
TRAINING_TIMEOUT_S = 6 * 3600.0
"""The longest a pilot waits for a condition's training to end."""

Run = Callable[..., Awaitable[Any]]
"""``Database.run``: a function of a session run in a transaction, awaited."""


@dataclass
class PilotProgress:
    """How far a pilot of ``total`` simulated participants is: what the dashboard shows."""

    slug: str
    total: int
    teacher: str
    speed: float
    joined: int = 0
    finished: int = 0
    failed: int = 0
    pages: dict[int, str] = field(default_factory=dict)
    """The page each participant (by index) is on."""
    codes: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    done: bool = False

    def as_dict(self) -> dict[str, Any]:
        """The progress as the API shows it."""
        return {
            "slug": self.slug,
            "total": self.total,
            "teacher": self.teacher,
            "speed": self.speed,
            "joined": self.joined,
            "finished": self.finished,
            "failed": self.failed,
            "pages": [self.pages[i] for i in sorted(self.pages)],
            "codes": list(self.codes),
            "errors": list(self.errors),
            "done": self.done,
        }


@dataclass(frozen=True)
class PilotTarget:
    """Where the pilots go: the server's HTTP base address and its database's ``run``."""

    base_url: str
    run: Run

    @property
    def ws_url(self) -> str:
        """The live socket's address."""
        scheme, rest = self.base_url.split("://", 1)
        return f"{'wss' if scheme == 'https' else 'ws'}://{rest.rstrip('/')}/ws/live"


async def _join(http: httpx.AsyncClient, slug: str, language: str) -> dict[str, Any]:
    """Join as the study link does; waits out the join limit (429, ``Retry-After``)."""
    while True:
        response = await http.post(f"/api/studies/{slug}/participants", json={"language": language})
        if response.status_code != 429:
            response.raise_for_status()
            return response.json()
        await asyncio.sleep(float(response.headers.get("Retry-After", "1")))


async def train(target: PilotTarget, token: str, teacher: str, seed: int) -> None:
    """One condition's training page: the teacher's presses until ``training_end``."""
    finished: set[tuple[int, int]] = set()
    page = SimulatedPage(target.ws_url, token, Network(), seed=seed)

    def understood(page: SimulatedPage, paint: Paint) -> None:
        header = paint.header
        key = (int(header["run"]), int(header["episode"]))
        familiar = header["phase"] == "familiarization"
        if familiar and paint.step >= FAMILIARIZATION_STEPS and key not in finished:
            finished.add(key)
            page.send({"type": "finish", "t": page.browser_time() * 1000.0})

    page.on_paint = understood
    for attempt in range(RECONNECTS + 1):
        await page.open(resume=attempt > 0)
        try:
            if page.behaviour is None:
                welcome = await page.wait_type("welcome")
                # The env as the server makes it (env_kwargs and env_study included) and the
                # condition's oracle come from its row; the welcome only names the env.
                teaching = await target.run(training_teaching, token)
                page.behaviour = make_behaviour(teacher, teaching, tuple(welcome["kinds"]), seed)
                if "preference" in welcome["kinds"] and welcome["env"] in POTENTIALS:
                    page.answerer = PreferenceOracle(welcome["env"]).answer
            await page.wait_type("training_end", timeout=TRAINING_TIMEOUT_S)
            return
        except TimeoutError:
            if attempt == RECONNECTS:
                raise RuntimeError(f"the training did not end: {page.messages[-3:]}") from None
            await asyncio.sleep(1.0)
        finally:
            await page.close()
            page.closed.clear()


async def pilot_participant(
    target: PilotTarget,
    slug: str,
    teacher: str,
    seed: int,
    on_page: Callable[[str], None] = lambda kind: None,
) -> str:
    """One simulated participant through every page of the study; their anonymous code."""
    rng = random.Random(seed)
    # A connection idle for a second is not reused: the server closes idle keep-alive
    # connections after a few seconds (keep_alive_s), and a request sent on one as it closes
    # fails (httpx.ReadError) after a long training on the WebSocket.
    limits = httpx.Limits(keepalive_expiry=1.0)
    async with httpx.AsyncClient(base_url=target.base_url, timeout=60, limits=limits) as http:
        described = (await http.get(f"/api/studies/{slug}")).raise_for_status().json()
        state = await _join(http, slug, described["languages"][0])
        token = state["token"]
        await target.run(mark_pilot, token)
        headers = {"Authorization": f"Bearer {token}"}
        while (kind := state["page"]["kind"]) != "done":
            on_page(kind)
            if kind == "check":  # on loopback a simulated page passes a study's limits
                await take_check(check_url(target.ws_url), token)
                response = await http.get("/api/participant", headers=headers)
            elif kind == "training":
                await train(target, token, teacher, seed)
                response = await http.get("/api/participant", headers=headers)
            else:
                _, form = await target.run(form_of_page, token)
                answers = (
                    plausible_answers(form, rng)
                    if form is not None
                    else ({"consent": True} if kind == "consent" else {})
                )
                response = await http.post(
                    f"/api/participant/pages/{state['page']['index']}",
                    json={"answers": answers},
                    headers=headers,
                )
            response.raise_for_status()
            state = response.json()
        on_page("done")
        return str(state["code"])


async def run_pilot(
    target: PilotTarget, progress: PilotProgress, seed: int = 0, at_once: int = 8
) -> PilotProgress:
    """``progress.total`` simulated participants, ``at_once`` of them at a time; the progress,
    filled in as they go (a participant who fails is counted and named, the others go on)."""
    gate = asyncio.Semaphore(at_once)

    async def one(index: int) -> None:
        async with gate:
            progress.joined += 1

            def on_page(kind: str) -> None:
                progress.pages[index] = kind

            try:
                code = await pilot_participant(
                    target, progress.slug, progress.teacher, seed * 10_000 + index, on_page
                )
            except Exception as err:  # noqa: BLE001 - one pilot's failure is reported, not fatal
                log.warning(
                    "pilot participant %d of %s failed: %s",
                    index,
                    progress.slug,
                    err,
                    exc_info=True,
                )
                progress.failed += 1
                progress.errors.append(f"participant {index + 1}: {err}")
                return
            progress.finished += 1
            progress.codes.append(code)

    try:
        await asyncio.gather(*(one(i) for i in range(progress.total)))
    finally:
        progress.done = True
    return progress
