"""Nothing on the participant pages overlaps or spills at 1280 px, in German's long words: the
options of the demographics, the advice buttons beside the car (measured in real Chromium)."""

from __future__ import annotations

from typing import Any

import httpx

from server.i18n import t
from tests.server.conftest import DEMOGRAPHICS, add_study, fast_condition
from tests.web.browsing import SHOTS, form_title, new_tab

SLUG = "web-layout"

MEASURE_OPTIONS = """
() => [...document.querySelectorAll(".options label.check")].map((label) => {
  const box = (el) => { const r = el.getBoundingClientRect();
    return { left: r.left, right: r.right, top: r.top, bottom: r.bottom }; };
  return { text: label.textContent.trim(), label: box(label),
           span: box(label.querySelector("span")) };
})
"""

MEASURE_BUTTONS = """
() => [...document.querySelectorAll(".row.advice button")].map((button) => {
  const r = button.getBoundingClientRect();
  const span = button.querySelector("span");
  return { text: span.textContent, top: r.top, left: r.left, right: r.right,
           overflow: span.scrollWidth - span.clientWidth,
           spill: span.getBoundingClientRect().right - r.right };
})
"""


def overlaps(a: dict[str, float], b: dict[str, float]) -> bool:
    return (
        a["left"] < b["right"] - 0.5
        and b["left"] < a["right"] - 0.5
        and (a["top"] < b["bottom"] - 0.5 and b["top"] < a["bottom"] - 0.5)
    )


def cookie(page: Any, url: str, slug: str, token: str) -> None:
    page.context.add_cookies(
        [{"name": f"coachable-{slug}", "value": token, "url": f"{url}/s/{slug}"}]
    )


def test_german_demographics_options_do_not_overlap_at_1280_px(
    web_server: Any, browser: Any
) -> None:
    slug = f"{SLUG}-form"
    add_study(web_server.db, slug, fast_condition())
    with httpx.Client(base_url=web_server.url, timeout=30) as client:
        r = client.post(f"/api/studies/{slug}/participants", json={"language": "de"})
        token = r.json()["token"]
        client.post(
            "/api/participant/pages/0",
            json={"answers": {"consent": True}},
            headers={"Authorization": f"Bearer {token}"},
        ).raise_for_status()
    page = new_tab(browser, "de")
    cookie(page, web_server.url, slug, token)
    page.goto(f"{web_server.url}/s/{slug}")
    if page.locator("h1").inner_text() == t("de", "code.title"):
        page.locator("main form button[type=submit]").click()
    page.locator("h1").filter(has_text=form_title("demographics", "de")).wait_for()
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "layout-de-demographics.png"), full_page=True)
    options = page.evaluate(MEASURE_OPTIONS)
    assert any(o["text"] == "Grund-/Hauptschulabschluss" for o in options)
    for option in options:
        # The text stays inside its own label ...
        assert option["span"]["right"] <= option["label"]["right"] + 0.5, option
    for i, a in enumerate(options):
        for b in options[i + 1 :]:
            # ... and no label covers another.
            assert not overlaps(a["span"], b["label"]), (a, b)
            assert not overlaps(a["label"], b["label"]), (a, b)
    page.context.close()


def test_german_advice_buttons_sit_in_one_row_with_their_labels_inside(
    web_server: Any, browser: Any
) -> None:
    slug = f"{SLUG}-advice"
    add_study(web_server.db, slug, fast_condition(countdown_s=30.0))
    with httpx.Client(base_url=web_server.url, timeout=30) as client:
        token = client.post(f"/api/studies/{slug}/participants", json={"language": "de"}).json()[
            "token"
        ]
        for index, answers in ((0, {"consent": True}), (1, DEMOGRAPHICS), (2, {})):
            client.post(
                f"/api/participant/pages/{index}",
                json={"answers": answers},
                headers={"Authorization": f"Bearer {token}"},
            ).raise_for_status()
    page = new_tab(browser, "de")
    cookie(page, web_server.url, slug, token)
    page.goto(f"{web_server.url}/s/{slug}")
    page.get_by_test_id("advise-none").wait_for()
    page.screenshot(path=str(SHOTS / "layout-de-advice.png"))
    buttons = page.evaluate(MEASURE_BUTTONS)
    texts = [b["text"].replace("\u00ad", "") for b in buttons]  # without soft hyphens
    assert texts == ["Links", "Nicht beschleunigen", "Rechts"]
    assert len({round(b["top"]) for b in buttons}) == 1, buttons  # one row, 3 + 0
    for button in buttons:
        assert button["overflow"] <= 0 and button["spill"] <= 0.5, button
    page.context.close()
