"""The countdown between episodes runs to the end the server set, on the page's own clock.

The live socket is played by the test (Playwright's WebSocket route) as a server whose clock is
5 s behind the browser's: its pings tell the page the offset, and a countdown that arrives late
must show the seconds that are really left, not all of them and not none.
"""

from __future__ import annotations

import json
import re
import time
from typing import Any

from envs import study_info
from server.i18n import t
from tests.server.conftest import add_study, fast_condition, join_training
from tests.web.browsing import Flow, new_tab

SLUG = "web-countdown"
BEHIND_MS = 5000.0
"""How far the played server's clock is behind the browser's."""


def server_now() -> float:
    """The played server's clock, ms."""
    return time.time() * 1000.0 - BEHIND_MS


def welcome() -> dict[str, Any]:
    """What the server says first: a Mountain Car condition with advice."""
    info = study_info("mountain_car")
    return {
        "type": "welcome",
        "protocol": 1,
        "participant": "TESTCODE",
        "env": "mountain_car",
        "title": info.title,
        "kinds": ["advice"],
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
        "interaction_limit": None,
        "episodes": 7,
        "runs": 1,
        "familiarization": False,
        "resettable": False,
        "stoppable": False,
        "resumed": False,
        "t": server_now(),
    }


class PlayedServer:
    """The live socket's server side, played by the test: it answers the hello, then waits."""

    def __init__(self) -> None:
        self.route: Any = None
        self.received: list[str] = []

    def __call__(self, route: Any) -> None:
        self.route = route
        route.on_message(self.receive)

    def receive(self, message: str | bytes) -> None:
        kind = json.loads(message).get("type")
        self.received.append(kind)
        if kind == "hello":
            self.send(welcome())
            self.pings()

    def pings(self) -> None:
        """Clock-sync pings, as the server sends them every second."""
        for i in range(3):
            self.send({"type": "ping", "id": i, "t": server_now()})

    def send(self, message: dict[str, Any]) -> None:
        self.route.send(json.dumps(message))


def seconds_shown(page: Any, selector: str) -> int:
    """The whole seconds a countdown text on the page shows."""
    element = page.locator(f"{selector}:not(:empty)")
    element.wait_for()
    return int(re.search(r"(\d+)\s*s", element.inner_text()).group(1))


def test_a_late_countdown_shows_the_seconds_left_by_the_servers_end(
    web_server: Any, browser: Any
) -> None:
    lang = "en"
    add_study(web_server.db, SLUG, fast_condition())
    token = join_training(web_server.url, SLUG)
    page = new_tab(browser, lang)
    page.context.add_cookies(
        [{"name": f"coachable-{SLUG}", "value": token, "url": f"{web_server.url}/s/{SLUG}"}]
    )
    played = PlayedServer()
    page.route_web_socket(re.compile(r".*/ws/live$"), played)
    page.goto(f"{web_server.url}/s/{SLUG}")
    flow = Flow(page, lang, prefix=f"countdown-{lang}")
    page.get_by_test_id("advise-right").wait_for()  # the welcome arrived, with the pings
    assert played.route is not None

    # A 10 s countdown sent 8 s ago (by the server's clock): 2 s are left.
    played.pings()
    played.send(
        {"type": "countdown", "seconds": 10.0, "ends_at": server_now() + 2000, "episode": 1}
    )
    left = seconds_shown(page, "#message-text")
    assert 1 <= left <= 3, left
    assert page.locator("#message-text").inner_text() == t(lang, "training.starts_in", s=left)
    flow.shot("late-countdown")

    # After an episode, a countdown whose end has passed on the way shows none left.
    played.send(
        {
            "type": "episode_end",
            "phase": "training",
            "run": 1,
            "episode": 1,
            "episodes": 7,
            "outcome": "truncated",
            "ret": -200.0,
            "steps": 200,
            "success": False,
            "counted": True,
        }
    )
    console: list[str] = []
    page.on("console", lambda m: console.append(m.text))
    try:
        page.get_by_text(t(lang, "training.episode_over")).wait_for()
    except Exception:
        hellos = played.received.count("hello")
        raise AssertionError(f"{hellos} hellos; {page.inner_text('main')!r}; {console}") from None
    played.pings()
    played.send({"type": "countdown", "seconds": 5.0, "ends_at": server_now() - 1000, "episode": 2})
    assert seconds_shown(page, "#countdown") == 0
    assert page.locator("#countdown").inner_text() == t(lang, "training.next_episode", s=0)
    flow.shot("countdown-passed")
    page.context.close()
