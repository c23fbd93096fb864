"""Replays of recorded episodes: exact re-execution, frames, timeline, the player in Chromium."""

from __future__ import annotations

import asyncio
import dataclasses
import io
import re
import threading
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image
from sqlalchemy import delete, func, select

from envs import ENVS, make_env
from envs.frames import draw_overlay, frame_with_overlay
from envs.study import Overlay
from server.admin.accounts import create_admin
from server.admin.deps import COOKIE
from server.admin.replay import (
    Replay,
    frame_position,
    load_recording,
    replay_env,
    timeline,
)
from server.db.models import (
    Condition,
    Episode,
    Interaction,
    Participant,
    Step,
    Study,
    TrainingRun,
)
from server.live.agent_host import observation_list
from server.live.condition import FAMILIARIZATION_MAX_STEPS
from server.live.protocol import decode_frame
from server.live.sim_client import Network, OracleBehaviour
from server.participants.service import token_hash
from tests.admin.conftest import PASSWORD, USERNAME, log_in, make_app
from tests.admin.test_monitor import WAIT, RecordingPage, admin_cookie, participant_id
from tests.server.conftest import LiveServer, add_study, fast_condition, join_training, start_server
from tests.web import conftest as web

browser = web.browser  # Debian's headless Chromium, as the participant web app's tests use it

STEP_WAIT = 0.1


def decode(png: bytes) -> np.ndarray:
    """A PNG as an RGB array."""
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


# -- replays of episodes written straight into the database ---------------------------------------


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """An app without its lifespan on one database for the module's recorded episodes."""
    made = make_app(tmp_path_factory.mktemp("recordings") / "coachable.db")
    yield made
    made.state.db.close()


def record_episode(session: Any, env_name: str, seed: int, steps: int) -> int:
    """An episode of random actions in ``env_name`` stored as a live session stores one."""
    study = Study(slug=f"rec-{env_name}-{seed}", name=env_name)
    session.add(study)
    session.flush()
    condition = Condition(
        study_id=study.id,
        position=0,
        name=env_name,
        env=env_name,
        algorithm="tamer",
        interaction="feedback",
        step_wait_ms=100,
        episodes_per_run=1,
        runs=1,
    )
    participant = Participant(
        study_id=study.id,
        token_hash=token_hash(f"token-{env_name}-{seed}"),
        code=f"{env_name[:4].upper()}{seed:04d}",
        condition_order=[0],
    )
    session.add_all([condition, participant])
    session.flush()
    run = TrainingRun(
        participant_id=participant.id,
        condition_id=condition.id,
        kind="training",
        number=1,
        seed=seed,
        config={},
    )
    session.add(run)
    session.flush()
    episode = Episode(run_id=run.id, index=0, number=1, seed=seed, outcome="reset", t_started=99.0)
    session.add(episode)
    session.flush()
    env = make_env(env_name)
    rng = np.random.default_rng(seed)
    state, _ = env.reset(seed=seed)
    for k in range(steps):
        action = int(rng.integers(env.action_space.n))
        t = 100.0 + 0.1 * k  # each frame sent at t, painted 20 ms later, executed 100 ms later
        following, reward, terminated, truncated, _ = env.step(action)
        session.add(
            Step(
                episode_id=episode.id,
                index=k,
                observation=observation_list(state),
                planned=(action + 1) % int(env.action_space.n),
                executed=action,
                reward=float(reward),
                terminated=terminated,
                truncated=truncated,
                t_planned=t,
                t_due=t,
                t_sent=t,
                t_shown=t + 0.02,
                t_executed=t + 0.1,
            )
        )
        # Feedback pressed halfway through each third step's time on screen.
        if k % 3 == 0:
            session.add(
                Interaction(
                    run_id=run.id,
                    episode_id=episode.id,
                    client_id=f"f{k}",
                    kind="feedback",
                    value=1 if k % 2 else -1,
                    step=k,
                    t_browser=t,
                    t_server=t + 0.07,
                    t_received=t + 0.08,
                    accepted=True,
                    credited=[[k, 1.0]],
                )
            )
        state = following
        if terminated or truncated:
            break
    return episode.id


@pytest.mark.parametrize("env_name", list(ENVS))
def test_replay_re_creates_every_frame_of_a_recorded_episode(store, env_name):
    episode_id = store.state.db.call(record_episode, env_name, 5, 12)
    recording = store.state.db.call(load_recording, episode_id)
    replay = Replay(recording)
    n = len(recording.steps)
    assert replay.exact and replay.frames == replay.playable == n + 1
    # The test's own run of the same seed and actions: frame k is state k, planned overlay.
    env = make_env(env_name)
    env.reset(seed=5)
    height, width = env.render().shape[:2]
    assert replay.size == (width, height)
    for k in range(n + 1):
        planned = recording.steps[k].planned if k < n else None
        frame = decode(replay.frame_png(k))
        assert frame.shape == (height, width, 3)
        assert np.array_equal(frame, frame_with_overlay(env, planned)), k
        if k < n:
            env.step(recording.steps[k].executed)
    # Back to the start, from the kept frames or by running again: the same picture.
    assert replay.frame_png(0) == replay.frame_png(0)


def test_timeline_puts_each_interaction_at_its_corrected_time(store):
    episode_id = store.state.db.call(record_episode, "gridworld", 3, 10)
    recording = store.state.db.call(load_recording, episode_id)
    t = timeline(recording, Replay(recording))
    # Frames painted at 100.02 + 0.1 k; each feedback at 100.07 + 0.1 k, half a frame later.
    assert t["frames"]["t"][:3] == pytest.approx([0.0, 0.1, 0.2])
    assert [i["step"] for i in t["interactions"]] == [0, 3, 6, 9]
    assert [i["frame"] for i in t["interactions"]] == [0, 3, 6, 9]
    # The last step's frame ends when its action executed, 80 ms after the paint: 50 / 80.
    assert [i["position"] for i in t["interactions"]] == pytest.approx([0.5, 3.5, 6.5, 9.625])
    assert [i["label"] for i in t["interactions"]] == ["bad", "good", "bad", "good"]
    assert t["interactions"][1]["credited"] == [[3, 1.0]]
    assert t["steps"][2]["return"] == pytest.approx(sum(s.reward for s in recording.steps[:3]))


def test_frame_position_of_times_between_and_beyond_the_frames():
    starts, end = [10.0, 10.1, 10.2, 10.3], 10.4
    assert frame_position(10.15, starts, end) == pytest.approx(1.5)
    assert frame_position(10.35, starts, end) == pytest.approx(3.5)
    assert frame_position(9.0, starts, end) == 0.0
    assert 3.999 < frame_position(10.4, starts, end) < 4.0
    # A frame that was never on screen (its successor painted at the same time) is skipped.
    assert frame_position(10.05, [10.0, 10.1, 10.1], 10.2) == pytest.approx(0.5)
    assert frame_position(10.15, [10.0, 10.1, 10.1], 10.2) == pytest.approx(2.5)


def test_a_replay_that_differs_from_its_recording_shows_no_wrong_frame(store):
    admin_client = TestClient(store)
    assert log_in(admin_client).status_code == 303
    db = store.state.db
    episode_id = db.call(record_episode, "mountain_car", 8, 12)

    def shift(session: Any, index: int, by: float) -> None:
        step = session.scalar(
            select(Step).where(Step.episode_id == episode_id, Step.index == index)
        )
        step.observation = [step.observation[0] + by, *step.observation[1:]]

    db.call(shift, 7, 5e-7)  # within the tolerance of 1e-6: still exact
    assert Replay(db.call(load_recording, episode_id)).exact
    db.call(shift, 7, 1e-3)
    replay = Replay(db.call(load_recording, episode_id))
    assert not replay.exact and replay.divergence.step == 7 and replay.playable == 7
    assert replay.divergence.difference == pytest.approx(1e-3 + 5e-7, rel=1e-3)
    with pytest.raises(IndexError):
        replay.frame_png(7)
    served = admin_client.get(f"/api/admin/episodes/{episode_id}/timeline").json()
    assert served["exact"] is False and served["divergence"]["step"] == 7
    assert (served["frames"]["count"], served["frames"]["playable"]) == (13, 7)
    assert len(served["steps"]) == 12, "the stored observations are all there to read"
    frames = f"/api/admin/episodes/{episode_id}/frames"
    assert admin_client.get(f"{frames}/6.png").status_code == 200
    assert admin_client.get(f"{frames}/7.png").status_code == 409
    assert admin_client.get(f"{frames}/13.png").status_code == 404
    # A step row that is missing: the replay stops before it.
    db.call(lambda s: s.execute(delete(Step).where(Step.episode_id == episode_id, Step.index == 4)))
    gap = Replay(db.call(load_recording, episode_id))
    assert gap.divergence.step == 4 and "missing" in gap.divergence.reason
    page = admin_client.get(f"/admin/replay/{episode_id}")
    assert page.status_code == 200 and 'data-episode="' in page.text
    assert admin_client.get("/admin/replay/999999").status_code == 404


def test_familiarization_replays_without_the_usual_step_limit():
    assert replay_env("mountain_car", familiarization=True).max_steps == FAMILIARIZATION_MAX_STEPS
    assert replay_env("mountain_car", familiarization=False).max_steps == 200


# -- a live participant's episode ------------------------------------------------------------------


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A server on which a simulated participant gave TAMER feedback, reset episode 1 and
    finished the run in episode 2."""
    server = start_server(tmp_path_factory.mktemp("replay") / "coachable.db")
    server.db.call(create_admin, USERNAME, PASSWORD)
    add_study(
        server.db,
        "replay",
        fast_condition(
            name="Feedback",
            algorithm="tamer",
            interaction="feedback",
            hyperparameters={"f": {"alpha": 0.05}},
            step_wait_ms=round(STEP_WAIT * 1000),
        ),
    )
    token = join_training(server.url, "replay")

    async def scenario():
        # Painted as soon as they arrive; pressed 5-15 ms after the paint, well inside a step.
        page = RecordingPage(
            server.ws_url,
            token,
            Network(delay=0.002, refresh=None),
            OracleBehaviour("mountain_car", ("feedback",), 0.3, reaction=(0.005, 0.015), seed=3),
            seed=3,
        )
        await page.open()
        await page.wait_paint(lambda p: p.header["episode"] == 1 and p.step >= 40, timeout=WAIT)
        page.send({"type": "reset", "t": page.browser_time() * 1000})
        await page.wait_paint(lambda p: p.header["episode"] == 2 and p.step >= 3, timeout=WAIT)
        page.send({"type": "finish", "t": page.browser_time() * 1000})
        await page.wait_type("training_end", timeout=WAIT)
        await page.close()
        return page

    page = asyncio.run(scenario())
    yield {"server": server, "token": token, "page": page, "cookie": admin_cookie(server)}
    server.stop()


def episodes_of(server: LiveServer, token: str) -> list[Episode]:
    """The participant's episodes in order."""
    return server.db.call(
        lambda s: list(
            s.scalars(
                select(Episode)
                .join(TrainingRun, TrainingRun.id == Episode.run_id)
                .join(Participant, Participant.id == TrainingRun.participant_id)
                .where(Participant.token_hash == token_hash(token))
                .order_by(Episode.index)
            )
        )
    )


def test_replay_of_a_live_episode_shows_exactly_what_the_participant_saw(recorded):
    server, page = recorded["server"], recorded["page"]
    first = episodes_of(server, recorded["token"])[0]
    assert first.outcome == "reset"
    with httpx.Client(base_url=server.url, cookies={COOKIE: recorded["cookie"]}) as client:
        served = client.get(f"/api/admin/episodes/{first.id}/timeline").json()
        steps = server.db.call(
            lambda s: list(
                s.scalars(select(Step).where(Step.episode_id == first.id).order_by(Step.index))
            )
        )
        n = len(steps)
        assert served["exact"] and n == first.steps >= 40
        assert served["frames"]["count"] == served["frames"]["playable"] == n + 1
        assert [s["observation"] for s in served["steps"]] == [s.observation for s in steps]
        # The first frame of each step the page received, as the page drew it: the PNG and the
        # overlay from the header. The replay's frame k must be that picture.
        seen: dict[int, tuple[dict[str, Any], bytes]] = {}
        for data in page.received:
            header, png = decode_frame(data)
            if header["episode"] == 1 and header["step"] not in seen:
                seen[header["step"]] = (header, png)
        assert sorted(seen) == list(range(n + 1)), "the reset left step n on screen"
        env = make_env("mountain_car")
        env.reset(seed=0)
        size = env.render().shape
        assert size == (400, 600, 3)
        for k in range(n + 1):
            response = client.get(f"/api/admin/episodes/{first.id}/frames/{k}.png")
            assert response.status_code == 200 and response.headers["content-type"] == "image/png"
            header, png = seen[k]
            if k < n:
                assert header["observation"] == steps[k].observation
            overlay = Overlay(**{**header["overlay"], "slots": tuple(header["overlay"]["slots"])})
            if k == n:  # the last frame shows the state without a plan
                overlay = dataclasses.replace(overlay, lit=None)
            saw = draw_overlay(decode(png), overlay)
            frame = decode(response.content)
            assert frame.shape == size
            assert np.array_equal(frame, saw), k


def test_timeline_lists_every_interaction_of_the_episode_at_its_step(recorded):
    server, page = recorded["server"], recorded["page"]
    first = episodes_of(server, recorded["token"])[0]
    stored = server.db.call(
        lambda s: list(
            s.scalars(
                select(Interaction)
                .where(Interaction.episode_id == first.id)
                .order_by(Interaction.t_server)
            )
        )
    )
    with httpx.Client(base_url=server.url, cookies={COOKIE: recorded["cookie"]}) as client:
        marks = client.get(f"/api/admin/episodes/{first.id}/timeline").json()["interactions"]
    assert len(stored) >= 5 and len(marks) == len(stored)
    assert [(m["id"], m["kind"], m["value"], m["step"], m["accepted"]) for m in marks] == [
        (i.id, i.kind, i.value, i.step, i.accepted) for i in stored
    ]
    assert [m["credited"] for m in marks] == [i.credited for i in stored]
    assert [m["t_server"] for m in marks] == [i.t_server for i in stored]
    # The step the page had on screen at each press, and where its corrected time falls.
    truth = {p.id: p.step for p in page.presses}
    for mark, row in zip(marks, stored, strict=True):
        assert mark["step"] == truth[row.client_id]
        assert mark["frame"] == mark["step"], "corrected press times fall in their step's frame"


def test_recorded_episodes_are_listed_with_their_replays(recorded):
    server, token = recorded["server"], recorded["token"]
    pid = participant_id(server, token)
    episodes = episodes_of(server, token)
    with httpx.Client(base_url=server.url, cookies={COOKIE: recorded["cookie"]}) as client:
        listing = client.get("/admin/participants?study=replay")
        assert listing.status_code == 200 and f"/admin/participants/{pid}" in listing.text
        detail = client.get(f"/admin/participants/{pid}")
        assert detail.status_code == 200
        for episode in episodes:
            assert f'href="/admin/replay/{episode.id}"' in detail.text
        record = client.get(f"/api/admin/participants/{pid}").json()
    (run,) = record["runs"]
    assert run["status"] == "finished_early"
    assert [(e["number"], e["outcome"]) for e in run["episodes"]] == [(1, "reset"), (2, "finished")]


def test_replays_refuse_anyone_not_logged_in(recorded):
    server = recorded["server"]
    first = episodes_of(server, recorded["token"])[0]
    with httpx.Client(base_url=server.url) as client:
        for path in (
            f"/api/admin/episodes/{first.id}/timeline",
            f"/api/admin/episodes/{first.id}/frames/0.png",
            "/api/admin/participants/1",
        ):
            assert client.get(path).status_code == 401, path
        client.cookies.set(COOKIE, "forged")
        assert client.get(f"/api/admin/episodes/{first.id}/frames/0.png").status_code == 401
        for path in (f"/admin/replay/{first.id}", "/admin/participants", "/admin/participants/1"):
            response = httpx.get(server.url + path, follow_redirects=False)
            assert response.status_code == 303 and response.headers["location"] == "/admin/login"


# -- the player and the monitor in Chromium --------------------------------------------------------


def training_in_background(
    server: LiveServer, token: str, stop: threading.Event
) -> threading.Thread:
    """A simulated participant training until ``stop`` is set, in its own thread and loop."""

    async def train():
        page = RecordingPage(server.ws_url, token)
        await page.open()
        while not stop.is_set():
            await asyncio.sleep(0.05)
        await page.close()

    thread = threading.Thread(target=asyncio.run, args=(train(),), daemon=True)
    thread.start()
    return thread


def test_replay_player_and_monitor_in_chromium(recorded, browser):
    server = recorded["server"]
    first = episodes_of(server, recorded["token"])[0]
    marks = server.db.call(
        lambda s: s.scalar(
            select(func.count(Interaction.id)).where(
                Interaction.episode_id == first.id, Interaction.kind == "feedback"
            )
        )
    )
    assert marks > 0
    add_study(server.db, "watched", fast_condition(name="Watched", step_wait_ms=300))
    token = join_training(server.url, "watched")
    pid = participant_id(server, token)
    stop = threading.Event()
    trainer = training_in_background(server, token, stop)
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    try:
        tab = context.new_page()
        tab.set_default_timeout(WAIT * 1000)
        tab.goto(f"{server.url}/admin/login")
        tab.fill("input[name=username]", USERNAME)
        tab.fill("input[name=password]", PASSWORD)
        tab.click("button[type=submit]")
        tab.wait_for_url(f"{server.url}/admin")
        tab.goto(f"{server.url}/admin/replay/{first.id}")
        counter = tab.locator("#step-counter")
        counter.filter(has_text="0 / ").wait_for()
        # Every feedback is drawn on the timeline, as ▲ good or ▼ bad.
        assert tab.locator("svg#timeline .mark.good, svg#timeline .mark.bad").count() == marks
        # Every mark that appears while the episode plays, and where, against the frame.
        tab.evaluate(
            """() => {
              window.reached = [];
              window.markBoxes = [];
              const canvas = document.getElementById("canvas");
              new MutationObserver((changes) => {
                for (const c of changes) for (const n of c.addedNodes) {
                  window.reached.push(n.textContent);
                  if (!n.isConnected) continue; // replaced already: never on screen
                  const [b, f] = [n.getBoundingClientRect(), canvas.getBoundingClientRect()];
                  window.markBoxes.push({ badge: [b.left, b.top, b.right, b.bottom],
                                          canvas: [f.left, f.top, f.right, f.bottom] });
                }
              }).observe(document.getElementById("badges"), { childList: true });
            }"""
        )
        tab.click("[data-testid=play]")
        tab.wait_for_function(
            "() => parseInt(document.getElementById('step-counter').textContent, 10) >= 3"
        )
        # Feedback shows under the frame when the playback reaches its corrected time.
        tab.wait_for_function("() => window.reached.some((t) => /good|bad/.test(t))")
        tab.keyboard.press("Home")  # stops, back to the first frame
        assert counter.text_content().startswith("0 / ")
        tab.keyboard.press("ArrowRight")
        assert counter.text_content().startswith("1 / ")
        # Paused on a press's frame (a click on its row), its mark is under the frame.
        tab.locator("#events tbody tr").first.click()
        first_mark = tab.locator("[data-testid=frame-mark]").first
        first_mark.wait_for()
        assert first_mark.text_content() in ("+ good", "− bad")
        # Each mark is shown beside the frame, never on it (where it covered what was pressed on).
        boxes = tab.evaluate("() => window.markBoxes")
        assert boxes
        for box in boxes:
            left, top, right, bottom = box["badge"]
            c_left, c_top, c_right, c_bottom = box["canvas"]
            assert right > left and bottom > top, "the mark is shown"
            overlaps = left < c_right and right > c_left and top < c_bottom and bottom > c_top
            assert not overlaps, box
        # The monitor shows the participant who is training now.
        tab.goto(f"{server.url}/admin/monitor")
        row = tab.locator(f'tr[data-participant="{pid}"]')
        row.wait_for()
        code = server.db.call(lambda s: s.get(Participant, pid).code)
        assert code in row.text_content() and "Watched" in row.text_content()
        # With the current episode's attention: seconds hidden / idle, and its events.
        attention = row.get_by_test_id("attention").inner_text()
        assert re.match(r"\d+\.\d / \d+\.\d\s+\d+ events", attention), attention
    finally:
        context.close()
        stop.set()
        trainer.join(30)
