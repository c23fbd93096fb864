"""How steadily the training page shows the steps, with the playout buffer off and adaptive.

The script starts ``coachable serve`` as its own process on a fresh SQLite file with two
Mountain Car conditions at the env's pace (68 ms), one with ``playout = "off"`` and one with
``"adaptive"``, and opens one participant's training page of each in headless Chromium, the two
at once: first behind a TCP proxy on loopback that delays every chunk of each direction by
120 ± 30 ms (uniform; never before the chunk before it, as TCP keeps order), then directly on
loopback. After ``--seconds`` of steps it stops the server and reads the steps back.

Per page it prints the share of steps that stayed on screen for less than two display
refreshes (33.3 ms) and for more than 1.5 step waits, from the stored ``t_shown`` of
consecutive steps (a frame never painted gives its step no time on screen and is counted among
the short ones), and the display delay the page added: paint time minus the frame's arrival on
the page, median and p99.

Run: ``python benchmarks/playout.py`` (defaults: 12 s of steps per network).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402

from tests.web.conftest import CHROMIUM_ARGS  # noqa: E402
from tests.web.jitter_proxy import JitterProxy  # noqa: E402
from tests.web.painting import RECORD_PAINTS, page_record  # noqa: E402

STEP_WAIT_MS = 68
TWO_REFRESHES_MS = 2 * 1000 / 60
MODES = ("off", "adaptive")
NETWORKS = (("120 ± 30 ms", True), ("loopback", False))


@dataclass
class Row:
    """One page: its network, its playout, what its steps did on screen."""

    network: str
    playout: str
    steps: int
    short: float
    """Percent of steps on screen for less than two refreshes."""
    long: float
    """Percent of steps on screen for more than 1.5 step waits."""
    delay_p50: float
    delay_p99: float
    dropped: int


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


def prepare_database(path: Path) -> None:
    """A migrated database with a study per playout mode."""
    from server.db.engine import Database
    from server.db.migrate import upgrade
    from server.studies.service import create_study
    from server.studies.spec import ConditionSpec, StudySpec

    url = f"sqlite:///{path}"
    upgrade(url)
    db = Database(url)
    for mode in MODES:
        condition = ConditionSpec(
            name=f"Playout {mode}",
            env="mountain_car",
            algorithm="advice",
            interaction="advice",
            step_wait_ms=STEP_WAIT_MS,
            episodes_per_run=5,
            runs=1,
            familiarization=False,
            countdown_s=0.5,
            playout=mode,
        )
        spec = StudySpec(
            slug=f"playout-{mode}", name=mode, condition_order="fixed", conditions=[condition]
        )
        db.call(create_study, spec)
    db.close()


def join(base: str, slug: str) -> tuple[str, str]:
    """A participant of ``slug`` moved on to the training page; their token and code."""
    with httpx.Client(base_url=base, timeout=30) as client:
        r = client.post(f"/api/studies/{slug}/participants", json={"language": "en"})
        r.raise_for_status()
        token, code = r.json()["token"], r.json()["code"]
        headers = {"Authorization": f"Bearer {token}"}
        demographics = {
            "gender": "female",
            "age": "21_29",
            "education": "bachelor",
            "rl_familiarity": "heard",
        }  # the API checks answers as the form does: every required one
        for page, answers in ((0, {"consent": True}), (1, demographics), (2, {})):
            r = client.post(
                f"/api/participant/pages/{page}", json={"answers": answers}, headers=headers
            )
            r.raise_for_status()
    return token, code


def on_screen(db_path: Path, code: str) -> tuple[list[float], int]:
    """How long (ms) each step of the participant's first episode stayed on screen, from its
    stored ``t_shown`` to the next painted step's (0: never painted), and the frames dropped."""
    where = (
        "FROM episode e JOIN training_run r ON e.run_id = r.id "
        "JOIN participant p ON r.participant_id = p.id WHERE p.code = ? AND e.number = 1"
    )
    with sqlite3.connect(db_path) as con:
        shown = [
            t
            for (t,) in con.execute(
                f"SELECT s.t_shown FROM step s WHERE s.episode_id IN (SELECT e.id {where}) "
                'ORDER BY s."index"',
                (code,),
            )
        ]
        query = f"SELECT COALESCE(SUM(e.frames_dropped), 0) {where}"
        dropped = con.execute(query, (code,)).fetchone()[0]
    painted = [k for k, t in enumerate(shown) if t is not None]
    durations = []
    for k, after in zip(painted, painted[1:], strict=False):
        durations += [0.0] * (after - k - 1)  # steps between: never on screen
        durations.append((shown[after] - shown[k]) * 1000.0)
    return durations, dropped


def run_pages(
    browser: Any, port: int, proxied: bool, seconds: float
) -> dict[str, tuple[str, list[dict[str, Any]]]]:
    """Both playout modes at once on one network for ``seconds``: per mode, the participant's
    code and the page's account of its paints."""
    proxy = JitterProxy(port, delay_ms=120, jitter_ms=30, seed=1).start() if proxied else None
    base = f"http://127.0.0.1:{proxy.port if proxy else port}"
    pages, codes = {}, {}
    try:
        for mode in MODES:
            slug = f"playout-{mode}"
            token, codes[mode] = join(f"http://127.0.0.1:{port}", slug)
            context = browser.new_context(viewport={"width": 1280, "height": 720})
            context.add_cookies(
                [{"name": f"coachable-{slug}", "value": token, "url": f"{base}/s/{slug}"}]
            )
            page = context.new_page()
            page.add_init_script(RECORD_PAINTS)
            page.goto(f"{base}/s/{slug}")
            pages[mode] = page
        time.sleep(seconds)
        return {mode: (codes[mode], page_record(page).paints) for mode, page in pages.items()}
    finally:
        for page in pages.values():
            page.context.close()
        if proxy:
            proxy.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=12.0, help="steps per network, s")
    args = parser.parse_args()
    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("the benchmark needs Debian's chromium on PATH")
    from playwright.sync_api import sync_playwright

    results: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp:
        db_path = Path(tmp) / "playout.db"
        port = free_port()
        env = {
            **os.environ,
            "COACHABLE_SEED_DEMO": "false",
            "COACHABLE_JOINS_PER_ADDRESS": "100000",  # every page joins from this machine
            "PYTHONPATH": str(ROOT),
        }
        cmd = [sys.executable, "-m", "coachable", "serve", "--db", str(db_path)]
        prepare_database(db_path)
        server = subprocess.Popen(
            [*cmd, "--port", str(port)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            cwd=tmp,
        )
        measured = []
        try:
            deadline = time.time() + 60
            while True:
                try:
                    if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=1).is_success:
                        break
                except httpx.HTTPError:
                    pass
                if time.time() > deadline or server.poll() is not None:
                    raise RuntimeError("the server did not start")
                time.sleep(0.2)
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(
                    executable_path=chromium, headless=True, args=CHROMIUM_ARGS
                )
                for network, proxied in NETWORKS:
                    measured.append((network, run_pages(browser, port, proxied, args.seconds)))
                browser.close()
        finally:
            server.send_signal(signal.SIGINT)
            try:
                server.wait(30)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()
        for network, pages in measured:
            for mode, (code, paints) in pages.items():
                durations, dropped = on_screen(db_path, code)
                delays = [p["painted"] - p["arrived"] for p in paints]
                n = max(1, len(durations))
                results.append(
                    Row(
                        network,
                        mode,
                        len(durations),
                        100.0 * sum(d < TWO_REFRESHES_MS for d in durations) / n,
                        100.0 * sum(d > 1.5 * STEP_WAIT_MS for d in durations) / n,
                        percentile(delays, 0.5),
                        percentile(delays, 0.99),
                        dropped,
                    )
                )

    print(f"Mountain Car at {STEP_WAIT_MS} ms, {args.seconds:.0f} s of steps per page, Chromium")
    print(
        f"{'network':<12} {'playout':<9} {'steps':>5} {'< 2 refr.':>9} {'> 1.5 steps':>11} "
        f"{'delay p50':>9} {'delay p99':>9} {'dropped':>7}"
    )
    for r in results:
        print(
            f"{r.network:<12} {r.playout:<9} {r.steps:>5} {r.short:>8.1f}% {r.long:>10.1f}% "
            f"{r.delay_p50:>7.1f}ms {r.delay_p99:>7.1f}ms {r.dropped:>7}"
        )
    print("delay: paint time minus the frame's arrival on the page (decode, buffer, refresh)")


if __name__ == "__main__":
    main()
