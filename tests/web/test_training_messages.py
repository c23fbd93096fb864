"""What the training page says and offers as the training moves on, in real Chromium.

The live socket is played by the test (Playwright's WebSocket route), so every situation comes
when the test says: the try-out's countdown and its end, an interaction limit that runs out, a
refusal, a countdown, a reset, the pause between two runs. Each check is of the text or state a
participant sees at that moment.
"""

from __future__ import annotations

import io
import json
import re
import struct
import time
from typing import Any

from PIL import Image
from playwright.sync_api import expect

from envs import study_info
from server.i18n import t
from tests.server.conftest import add_study, fast_condition, join_training
from tests.web.browsing import TIMEOUT, new_tab

SLUG = "web-training-messages"
EPISODES = 2
RUNS = 3
LIMIT = 2

RECORD_OUTCOMES = """
(() => {
  // Every text the episode's outcome showed, however briefly.
  window.__outcomes = [];
  document.addEventListener("DOMContentLoaded", () => {
    const element = document.getElementById("outcome");
    const seen = () => { if (element.textContent) window.__outcomes.push(element.textContent); };
    new MutationObserver(seen).observe(element, { childList: true, subtree: true,
      characterData: true });
  });
})();
"""


def _png() -> bytes:
    buffer = io.BytesIO()
    Image.new("RGB", (600, 400), (221, 226, 234)).save(buffer, format="PNG")
    return buffer.getvalue()


PNG = _png()


def welcome() -> dict[str, Any]:
    """A Mountain Car condition with feedback and advice, a limit, a try-out and the reset."""
    info = study_info("mountain_car")
    return {
        "type": "welcome",
        "protocol": 1,
        "participant": "TESTCODE",
        "env": "mountain_car",
        "title": info.title,
        "kinds": ["feedback", "advice"],
        "actions": [
            {
                "index": i,
                "name": a.name,
                "label": a.label,
                "glyph": a.glyph,
                "icon": a.icon,
                "keys": list(a.keys),
                "noop": a.noop,
            }
            for i, a in enumerate(info.actions)
        ],
        "feedback_keys": {k: list(v) for k, v in info.feedback_keys.items()},
        "step_wait_ms": 68,
        "interaction_limit": LIMIT,
        "episodes": EPISODES,
        "runs": RUNS,
        "familiarization": True,
        "resettable": True,
        "stoppable": False,
        "resumed": False,
        "t": time.time() * 1000.0,
        "playout_max_ms": None,
    }


class PlayedServer:
    """The live socket's server side, played by the test."""

    def __init__(self) -> None:
        self.route: Any = None
        self.received: list[dict[str, Any]] = []
        self.seq = 0

    def __call__(self, route: Any) -> None:
        self.route = route
        route.on_message(self.receive)

    def receive(self, message: str | bytes) -> None:
        data = json.loads(message)
        self.received.append(data)
        if data.get("type") == "hello":
            self.send(welcome())

    def kinds(self, kind: str) -> list[dict[str, Any]]:
        return [m for m in self.received if m.get("type") == kind]

    def send(self, message: dict[str, Any]) -> None:
        self.route.send(json.dumps(message))

    def frame(self, phase: str, run: int, episode: int, step: int, left: int | None) -> None:
        self.seq += 1
        header = {
            "type": "frame",
            "seq": self.seq,
            "phase": phase,
            "run": run,
            "runs": RUNS,
            "episode": episode,
            "episodes": EPISODES if phase == "training" else 1,
            "step": step,
            "planned": None,
            "overlay": {
                "kind": "segments",
                "x": 300,
                "y": 300,
                "size": 60,
                "slots": [0, 1, 2],
                "lit": 1,
            },
            "interactions_left": left,
            "observation": [0.0, 0.0],
            "t": time.time() * 1000.0,
        }
        head = json.dumps(header).encode()
        self.route.send(struct.pack(">I", len(head)) + head + PNG)

    def countdown(self, episode: int) -> None:
        now = time.time() * 1000.0
        self.send({"type": "countdown", "seconds": 5.0, "ends_at": now + 5000, "episode": episode})

    def episode_end(self, phase: str, run: int, episode: int, outcome: str, counted: bool) -> None:
        self.send(
            {
                "type": "episode_end",
                "phase": phase,
                "run": run,
                "episode": episode,
                "episodes": EPISODES,
                "outcome": outcome,
                "ret": -20.0,
                "steps": 20,
                "success": False,
                "counted": counted,
            }
        )


def wait_until(condition: Any, what: str) -> None:
    deadline = time.monotonic() + TIMEOUT / 1000
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def open_training(web_server: Any, browser: Any, lang: str) -> tuple[Any, PlayedServer]:
    """A participant's training page whose socket the test plays."""
    add_study(web_server.db, f"{SLUG}-{lang}", fast_condition())
    token = join_training(web_server.url, f"{SLUG}-{lang}")
    page = new_tab(browser, lang)
    page.context.add_cookies(
        [
            {
                "name": f"coachable-{SLUG}-{lang}",
                "value": token,
                "url": f"{web_server.url}/s/{SLUG}-{lang}",
            }
        ]
    )
    page.add_init_script(RECORD_OUTCOMES)
    played = PlayedServer()
    page.route_web_socket(re.compile(r".*/ws/live$"), played)
    page.goto(f"{web_server.url}/s/{SLUG}-{lang}")
    page.get_by_test_id("good").wait_for()  # the welcome arrived
    return page, played


def test_the_page_says_what_is_true_now_and_offers_only_what_is_possible(
    web_server: Any, browser: Any
) -> None:
    lang = "en"
    page, played = open_training(web_server, browser, lang)
    sent, message = page.locator("#sent"), page.locator("#message-text")
    good = page.get_by_test_id("good")

    # The advice keys are named with the action each stands for ("no acceleration": down).
    keys = page.locator("#keys")
    expect(keys).to_contain_text(f"{t(lang, 'keys.arrow_down')}: No acceleration")
    expect(keys).not_to_contain_text("same arrow")

    # The try-out's countdown is the try-out's, and finishing it is no failure.
    played.send(
        {
            "type": "run_start",
            "phase": "familiarization",
            "run": 0,
            "runs": RUNS,
            "episodes": 1,
            "episodes_done": 0,
        }
    )
    played.countdown(1)
    expect(message).to_have_text(t(lang, "familiarization.starts_in", s=5))
    played.frame("familiarization", 0, 1, 0, LIMIT)
    page.locator("#message").wait_for(state="hidden")
    page.get_by_test_id("finish").click()
    wait_until(lambda: played.kinds("finish"), "the finish")
    played.send(
        {
            "type": "episode_end",
            "phase": "familiarization",
            "run": 0,
            "episode": 1,
            "episodes": 1,
            "outcome": "finished",
            "ret": -5.0,
            "steps": 5,
            "success": False,
            "counted": False,
        }
    )
    played.send(
        {
            "type": "run_end",
            "phase": "familiarization",
            "run": 0,
            "runs": RUNS,
            "episodes_done": 0,
            "finished_early": True,
            "more": False,
        }
    )
    expect(message).to_have_text(t(lang, "familiarization.done"))

    # The first training episode: a mouse click on Good sends one Good; Enter afterwards
    # sends nothing more (the clicked button keeps no focus).
    played.send(
        {
            "type": "run_start",
            "phase": "training",
            "run": 1,
            "runs": RUNS,
            "episodes": EPISODES,
            "episodes_done": 0,
        }
    )
    played.countdown(1)
    expect(message).to_have_text(t(lang, "training.starts_in", s=5))
    played.frame("training", 1, 1, 0, LIMIT)
    page.locator("#message").wait_for(state="hidden")
    good.click()
    wait_until(lambda: played.kinds("feedback"), "the feedback")
    played.send(
        {
            "type": "ack",
            "id": played.kinds("feedback")[0]["id"],
            "kind": "feedback",
            "step": 0,
            "interactions_left": LIMIT - 1,
        }
    )
    expect(sent).to_have_text(t(lang, "training.sent_good"))
    page.keyboard.press("Enter")
    page.keyboard.press("Enter")
    page.get_by_test_id("advise-right").click()  # something the page sends after the Enters
    wait_until(lambda: played.kinds("advice"), "the advice")
    assert len(played.kinds("feedback")) == 1, played.kinds("feedback")

    # No interactions left: feedback and advice look and are disabled, the reset is not.
    played.frame("training", 1, 1, 1, 0)
    expect(good).to_be_disabled()
    expect(page.get_by_test_id("advise-none")).to_be_disabled()
    expect(page.get_by_test_id("reset")).to_be_enabled()
    played.send({"type": "error", "code": "interaction_limit", "message": "limit"})
    expect(sent).to_have_text(t(lang, "errors.interaction_limit"))

    # Before a reset the page says what it costs; after it, which episode it used up.
    hint = page.get_by_test_id("reset-hint")
    expect(hint).to_have_text(t(lang, "training.reset_hint", n=EPISODES))
    page.get_by_test_id("reset").click()
    wait_until(lambda: played.kinds("reset"), "the reset")
    played.episode_end("training", 1, 1, "reset", True)
    expect(message).to_have_text(t(lang, "training.reset_counted", i=1, n=EPISODES, left=1))
    # The episode is over, and so is what was said about its interactions.
    expect(sent).to_have_text("")

    # A press during the countdown is refused, and the refusal ends with the countdown.
    played.countdown(2)
    expect(page.locator("#countdown")).not_to_have_text("")  # the countdown is on the page
    page.keyboard.press("ArrowUp")
    expect(sent).to_have_text(t(lang, "errors.not_running"))
    played.frame("training", 1, 2, 0, LIMIT)
    page.locator("#message").wait_for(state="hidden")
    expect(sent).to_have_text("")
    expect(good).to_be_enabled()
    page.get_by_test_id("hud-left").filter(
        has_text=t(lang, "training.interactions_left", n=LIMIT)
    ).wait_for()

    # Between two runs the panel names the run that is over, not its last episode.
    played.episode_end("training", 1, 2, "truncated", True)
    played.send(
        {
            "type": "run_end",
            "phase": "training",
            "run": 1,
            "runs": RUNS,
            "episodes_done": EPISODES,
            "finished_early": False,
            "more": True,
        }
    )
    expect(message).to_have_text(t(lang, "training.run_over"))
    expect(page.get_by_test_id("hud-run")).to_have_text(t(lang, "training.run_done", i=1, n=RUNS))
    expect(page.get_by_test_id("hud-episode")).to_be_hidden()
    assert page.get_by_test_id("hud-episode").inner_text() == ""

    outcomes = page.evaluate("() => window.__outcomes")
    assert t(lang, "training.failure") in outcomes  # the run's last episode, truncated
    assert outcomes.count(t(lang, "training.failure")) == 1, outcomes  # not the try-out
    page.context.close()
