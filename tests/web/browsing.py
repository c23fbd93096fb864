"""What the browser tests share: a participant's tab that saves a screenshot of each page."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from server.forms.schema import load_template, localize

SHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"
TIMEOUT = 20_000  # ms Playwright waits for anything on a page
VIEWPORT = {"width": 1280, "height": 720}


class Flow:
    """One participant's browser tab, with a screenshot of each page it passes."""

    def __init__(self, page: Any, lang: str, prefix: str | None = None) -> None:
        self.page = page
        self.lang = lang
        self.prefix = prefix or lang
        self.shots = 0

    def shot(self, name: str) -> None:
        """Save the page as ``artifacts/screenshots/<prefix>-<n>-<name>.png``."""
        SHOTS.mkdir(parents=True, exist_ok=True)
        self.shots += 1
        self.page.screenshot(path=str(SHOTS / f"{self.prefix}-{self.shots:02d}-{name}.png"))

    def heading(self, text: str, timeout: float = TIMEOUT) -> None:
        """Wait for the page whose heading holds ``text``."""
        self.page.locator("h1").filter(has_text=text).wait_for(timeout=timeout)

    def submit(self) -> None:
        """Send the page's form."""
        self.page.locator("main form button[type=submit]").last.click()
        self.page.wait_for_load_state()

    def hud(self, testid: str, text: str) -> None:
        """Wait until the training page's display ``testid`` shows ``text``."""
        self.page.get_by_test_id(testid).filter(has_text=text).wait_for(timeout=TIMEOUT)

    def episode_running(self) -> None:
        """Wait until the message between episodes is gone: the agent is moving."""
        # A locator, not wait_for_function: the pages' policy forbids evaluating strings.
        self.page.locator("#message").wait_for(state="hidden", timeout=TIMEOUT)


def new_tab(browser: Any, lang: str) -> Any:
    """A fresh browser context at 1280×720 in ``lang``'s locale, and its page."""
    context = browser.new_context(viewport=VIEWPORT, locale="de-DE" if lang == "de" else "en-US")
    page = context.new_page()
    page.set_default_timeout(TIMEOUT)
    return page


def form_title(name: str, lang: str) -> str:
    """The title of the shipped form ``name`` in ``lang``."""
    return localize(load_template(name), lang)["title"]


def fill_choices(page: Any, choices: dict[str, str]) -> None:
    """Tick the option ``value`` of each question ``name``."""
    for name, value in choices.items():
        page.locator(f'input[name="{name}"][value="{value}"]').check()
