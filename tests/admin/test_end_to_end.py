"""A researcher's study from start to results, in real Chromium against uvicorn on loopback.

The admin, created as ``coachable admin create`` creates one, logs in through the login page,
loads the thesis's second Mountain Car study as a template, shortens it in the editor (one run
of one episode per condition, 10 ms steps, five evaluation episodes) and creates it. Six
simulated participants take it over real WebSockets, pressing the oracle's advice or feedback;
two of them end their runs early. Once the evaluation worker has evaluated every run, the
results page must show the p-values and means that scipy gives on the same paired numbers read
straight from the database, and the export zip downloaded from the study page must hold every
row. A POST without a login and one with a forged CSRF token are refused.
"""

from __future__ import annotations

import asyncio
import csv
import io
import re
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from scipy import stats
from sqlalchemy import JSON, text

from coachable.cli import main
from server.admin.deps import COOKIE
from server.live.sim_client import Network, OracleBehaviour, SimulatedPage
from tests.database import database_arg
from tests.server.conftest import DEMOGRAPHICS, LiveServer, start_server
from tests.web.conftest import browser  # noqa: F401 - the headless Chromium fixture

SHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"
SLUG = "e2e-mountain-car"
NAME = "Mountain Car, short"
USERNAME = "e2e-researcher"
PASSWORD = "a long enough password"
PARTICIPANTS = 6
FINISH_EARLY = {1: 40, 4: 60}
"""Participant index → the step after which they end each of their runs early."""
EVALUATION_EPISODES = 5
TIMEOUT = 30_000  # ms Playwright waits for anything on a page
WAIT = 180.0  # s the test waits for the participants and the evaluations
ANSWERS = {
    "consent": {"consent": True},
    "demographics": DEMOGRAPHICS,
    "instructions": {},
    "impression": {"impression": "it learned"},
    "final": {"easier": "advice", "better_results": "advice"},
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A study server of its own: the counts below are of this study's rows alone."""
    path = tmp_path_factory.mktemp("e2e") / "coachable.db"
    running = start_server(path)
    running.path = path
    yield running
    running.stop()


def shot(page: Any, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"e2e-{name}.png"), full_page=True)


def short_variant(toml: str) -> str:
    """The template, open, with one run of one episode per condition at 10 ms a step."""
    text_ = toml.replace('slug = "mountain-car-2"', f'slug = "{SLUG}"')
    text_ = re.sub(r'^name = ".*"$', f'name = "{NAME}"', text_, count=1, flags=re.M)
    text_ = text_.replace("is_open = false", "is_open = true")
    for key, value in (("episodes_per_run", "1"), ("runs", "1"), ("countdown_s", "0.2")):
        text_ = re.sub(rf"^{key} = .*$", f"{key} = {value}", text_, flags=re.M)
    text_ = re.sub(r"^familiarization = .*$", "familiarization = false", text_, flags=re.M)
    text_ = re.sub(r"^(interaction = .*)$", r"\1\nstep_wait_ms = 10", text_, flags=re.M)
    evaluation = f'[evaluation]\nepisodes = {EVALUATION_EPISODES}\nmodel = "q"\n\n'
    return text_.replace("[[conditions]]", evaluation + "[[conditions]]", 1)


# -- the participants ------------------------------------------------------------------------


async def train(server: LiveServer, token: str, index: int) -> None:
    """The live training page: the oracle's presses; an early finish where FINISH_EARLY says."""
    page = SimulatedPage(server.ws_url, token, Network(), seed=index)
    await page.open()
    welcome = await page.wait_type("welcome")
    kinds = tuple(k for k in welcome["kinds"] if k != "veto")
    page.behaviour = OracleBehaviour("mountain_car", kinds, 0.5, seed=index)
    finish_after = FINISH_EARLY.get(index)
    finished: set[int] = set()

    def finish(page: SimulatedPage, paint: Any) -> None:
        run = paint.header["run"]
        if finish_after is not None and paint.step >= finish_after and run not in finished:
            finished.add(run)
            page.send({"type": "finish", "t": page.browser_time() * 1000.0})

    page.on_paint = finish
    try:
        await page.wait_type("training_end", timeout=WAIT)
    finally:
        await page.close()


async def participate(server: LiveServer, index: int) -> str:
    """One participant through every page: forms over HTTP, training over the WebSocket."""
    async with httpx.AsyncClient(base_url=server.url, timeout=60) as http:
        joined = await http.post(f"/api/studies/{SLUG}/participants", json={"language": "en"})
        joined.raise_for_status()
        state = joined.json()
        token = state["token"]
        headers = {"Authorization": f"Bearer {token}"}
        while (kind := state["page"]["kind"]) != "done":
            if kind == "training":
                await train(server, token, index)
                response = await http.get("/api/participant", headers=headers)
            else:
                response = await http.post(
                    f"/api/participant/pages/{state['page']['index']}",
                    json={"answers": ANSWERS[kind]},
                    headers=headers,
                )
            response.raise_for_status()
            state = response.json()
        return state["code"]


def everyone(server: LiveServer) -> list[str]:
    """Every participant at once, on an event loop of their own (Playwright owns this thread's)."""

    async def together() -> list[str]:
        runs = (participate(server, i) for i in range(PARTICIPANTS))
        return await asyncio.wait_for(asyncio.gather(*runs), WAIT)

    with ThreadPoolExecutor(max_workers=1) as thread:
        return thread.submit(asyncio.run, together()).result()


# -- the same statistics, computed here ------------------------------------------------------


def query(server: LiveServer, sql: str, **columns: Any) -> list[Any]:
    statement = text(sql).columns(**columns) if columns else text(sql)
    return list(server.db.call(lambda s: s.execute(statement).all()))


def per_run(server: LiveServer) -> dict[str, dict[tuple[int, int], dict[str, float]]]:
    """Condition → (participant, try) → training return (an early run filled with its
    evaluation mean, thesis 5.3.2), accepted interactions and evaluation mean, from SQL."""
    runs = query(
        server,
        "SELECT r.id, r.participant_id, r.number, c.name, c.episodes_per_run, v.returns "
        "FROM training_run r JOIN condition c ON c.id = r.condition_id "
        "JOIN evaluation v ON v.run_id = r.id WHERE r.kind = 'training'",
        returns=JSON,
    )
    found: dict[str, dict[tuple[int, int], dict[str, float]]] = {}
    for run_id, participant, number, condition, episodes, evaluation in runs:
        returns = [
            r
            for (r,) in query(
                server,
                f"SELECT ret FROM episode WHERE run_id = {run_id} AND counted ORDER BY number",
            )
        ]
        mean = float(np.mean(evaluation))
        filled = returns + [mean] * (episodes - len(returns))
        (interactions,) = query(
            server,
            "SELECT count(*) FROM interaction i JOIN episode e ON e.id = i.episode_id "
            f"WHERE i.run_id = {run_id} AND i.accepted AND e.counted",
        )[0]
        found.setdefault(condition, {})[(participant, number)] = {
            "training_return": float(sum(filled)),
            "interactions": float(interactions),
            "evaluation_return": mean,
        }
    return found


def cell(row: Any, selector: str) -> tuple[str, float | None]:
    """A table cell's text and the full-precision value in its ``data-value``."""
    element = row.locator(selector)
    value = element.get_attribute("data-value")
    return element.inner_text().strip(), None if value in (None, "None") else float(value)


def wait_for_evaluations(page: Any, base: str) -> dict[str, Any]:
    """The study's evaluation progress once nothing is pending or running."""
    deadline = time.monotonic() + WAIT
    while True:
        progress = page.request.get(f"{base}/api/admin/studies/{SLUG}/evaluations").json()
        if progress["finished"] and progress["total"] == 2 * PARTICIPANTS:
            return progress
        assert time.monotonic() < deadline, f"the evaluations did not finish: {progress}"
        time.sleep(0.5)


def table_counts(server: LiveServer) -> dict[str, int]:
    """Rows per exported table, counted in the database."""
    counts = {
        name: query(server, f"SELECT count(*) FROM {table}")[0][0]
        for name, table in (
            ("participants", "participant"),
            ("questionnaire_responses", "questionnaire_response"),
            ("runs", "training_run"),
            ("episodes", "episode"),
            ("steps", "step"),
            ("interactions", "interaction"),
            ("evaluations", "evaluation"),
        )
    }
    played = query(server, "SELECT returns FROM evaluation", returns=JSON)
    counts["evaluation_episodes"] = sum(len(r) for (r,) in played)
    return counts


def test_a_researcher_runs_a_study_from_a_template_to_its_results(
    server: LiveServer,
    browser: Any,  # noqa: F811
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO(PASSWORD + "\n"))
    db_arg = database_arg(server.path)
    assert main(["admin", "create", USERNAME, "--password-stdin", "--db", db_arg]) == 0
    context = browser.new_context(accept_downloads=True)
    page = context.new_page()
    page.set_default_timeout(TIMEOUT)
    base = server.url

    # The dashboard sends a stranger to the login page.
    page.goto(f"{base}/admin/studies/new")
    assert page.url.endswith("/admin/login")
    page.get_by_label("Name").fill(USERNAME)
    page.get_by_label("Password").fill(PASSWORD)
    page.get_by_role("button", name="Log in").click()
    page.locator("h1", has_text="Studies").wait_for()
    shot(page, "01-dashboard")

    # A study from the thesis's template, shortened in the editor.
    page.get_by_role("link", name="New study").click()
    page.select_option("select[name=template]", "mountain-car-2")
    page.get_by_role("button", name="Load template").click()
    editor = page.locator("textarea[name=toml]")
    assert 'slug = "mountain-car-2"' in editor.input_value()
    editor.fill(short_variant(editor.input_value()))
    shot(page, "02-new-study")
    page.get_by_role("button", name="Create study").click()
    page.locator("h1", has_text=NAME).wait_for()
    assert page.url.endswith(f"/admin/studies/{SLUG}")
    shot(page, "03-study")
    assert query(server, "SELECT episodes_per_run, runs, step_wait_ms FROM condition") == [
        (1, 1, 10),
        (1, 1, 10),
    ]

    codes = everyone(server)
    assert len(set(codes)) == PARTICIPANTS

    progress = wait_for_evaluations(page, base)
    assert (progress["done"], progress["failed"]) == (2 * PARTICIPANTS, 0)
    assert progress["episodes_done"] == 2 * PARTICIPANTS * EVALUATION_EPISODES
    page.get_by_role("link", name="results").click()
    page.locator("h1", has_text="Results").wait_for()
    shot(page, "04-results")
    section = page.locator("#evaluations")
    assert section.get_attribute("data-done") == str(2 * PARTICIPANTS)
    assert section.get_attribute("data-pending") == section.get_attribute("data-running") == "0"
    bar = page.locator("#evaluation-progress")
    assert (
        bar.get_attribute("value")
        == bar.get_attribute("max")
        == str(2 * PARTICIPANTS * EVALUATION_EPISODES)
    )

    # The results' tests against scipy on the same pairs, read straight from the database.
    runs = per_run(server)
    advice, tamer = runs["Advice"], runs["TAMER"]
    pairs = sorted(advice)
    assert len(pairs) == PARTICIPANTS and sorted(tamer) == pairs
    conditions = page.locator("#conditions tbody tr")
    for i in range(2):  # the study asks for Q alone; neither algorithm has a reward model
        assert conditions.nth(i).locator("td.model").inner_text() == "fused"
    shown = {}
    for row in page.locator("#between tbody tr").all():
        shown[row.get_attribute("data-metric")] = {
            "n": int(row.locator("td.n").inner_text()),
            "mean_a": cell(row, "td.mean-a"),
            "mean_b": cell(row, "td.mean-b"),
            "p": cell(row, "td.p"),
        }
    assert set(shown) == {"training_return", "interactions", "evaluation_return"}
    compared = 0
    for metric, on_page in shown.items():
        x = [advice[k][metric] for k in pairs]
        y = [tamer[k][metric] for k in pairs]
        assert on_page["n"] == PARTICIPANTS, metric
        for (displayed, value), expected in ((on_page["mean_a"], x), (on_page["mean_b"], y)):
            assert value == pytest.approx(float(np.mean(expected)), abs=1e-9), metric
            assert displayed == f"{np.mean(expected):.1f}", metric
        displayed, p = on_page["p"]
        if x == y:
            assert p is None and displayed == "–", metric
            continue
        expected_p = stats.wilcoxon(x, y).pvalue
        assert p == pytest.approx(expected_p, abs=1e-9), metric
        assert displayed == f"{expected_p:.5f}", metric
        compared += 1
    assert compared >= 2, f"too few tests had data to compare: {shown}"

    # The export downloaded from the study page holds every row of the database.
    page.goto(f"{base}/admin/studies/{SLUG}")
    with page.expect_download() as download:
        page.locator(f'a[href="/admin/studies/{SLUG}/export.zip"]').first.click()
    archive = zipfile.ZipFile(download.value.path())
    for name, count in table_counts(server).items():
        with archive.open(f"{SLUG}/{name}.csv") as f:
            rows = list(csv.DictReader(io.TextIOWrapper(f, "utf-8")))
        assert len(rows) == count, name
    assert table_counts(server)["steps"] > 0

    # Requests that change a study are refused without a login and with a forged CSRF token.
    target = f"{base}/admin/studies/{SLUG}/open"
    stranger = httpx.post(target, data={"is_open": "false"}, follow_redirects=False)
    assert stranger.status_code == 303 and stranger.headers["location"] == "/admin/login"
    cookie = next(c["value"] for c in context.cookies() if c["name"] == COOKIE)
    forged = httpx.post(
        target,
        data={"is_open": "false", "csrf_token": "forged-token"},
        cookies={COOKIE: cookie},
        follow_redirects=False,
    )
    assert forged.status_code == 403
    assert query(server, "SELECT is_open FROM study") == [(True,)]
    context.close()
