"""How many live sessions one machine holds: the study server under N simulated participants.

For each frame pipeline and each N, the script starts ``coachable serve`` as its own process on
a fresh SQLite file, joins N participants over HTTP and runs N simulated pages
(``server.live.sim_client``) over real WebSockets on loopback, on Mountain Car at 68 ms steps with
the thesis's oracle giving advice at 5 % per step. After a warm-up it measures for a while,
then stops everything and reads the steps back from the database.

A session is *held* when the p99 of step lateness (frame sent minus its deadline) is at most
10 ms and no frame was dropped (sent but never painted). The pipelines: ``palette`` (the envs'
index image as a palette PNG, the server's default) and ``baseline`` (gymnasium's ``render()`` and
Pillow's PNG at default settings), measured in the same run.

Run: ``python benchmarks/serve.py`` (defaults: N = 10 20 30 40 50, 20 s each, both pipelines).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402
import numpy as np  # noqa: E402

STEP_WAIT_MS = 68
ADVICE_PROBABILITY = 0.05
LATENESS_GOAL_MS = 10.0


@dataclass
class Result:
    """One pipeline at one N."""

    pipeline: str
    sessions: int
    p50: float
    p99: float
    fps: float
    dropped: int
    frames: int
    cpu_per_session: float
    """Percent of one core, server and workers together."""
    mb_per_session: float
    client_cpu: float
    floor_p99: float
    """p99 lateness of the bare probe process over the same window, ms."""

    @property
    def held(self) -> bool:
        """p99 lateness within the goal and no frame dropped."""
        return self.p99 <= LATENESS_GOAL_MS and self.dropped == 0


def free_port() -> int:
    """A free TCP port on loopback."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def process_tree(pid: int) -> list[int]:
    """``pid`` and its children (the worker processes)."""
    pids = [pid]
    for task in Path(f"/proc/{pid}/task").iterdir():
        children = (task / "children").read_text().split()
        pids += [int(c) for c in children]
    return pids


def cpu_seconds(pids: list[int]) -> float:
    """User plus system CPU seconds of ``pids``."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += int(fields[11]) + int(fields[12])
    return total / tick


def rss_mb(pids: list[int]) -> float:
    """Resident memory of ``pids`` in MB."""
    total = 0
    for pid in pids:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1])
    return total / 1024


PROBE = """
import asyncio, sys, time
async def main(seconds, step):
    start = time.monotonic() + step
    late = []
    for k in range(int(seconds / step)):
        due = start + k * step
        await asyncio.sleep(max(0.0, due - time.monotonic()))
        late.append(time.monotonic() - due)
    print(" ".join(f"{x:.6f}" for x in late))
asyncio.run(main(float(sys.argv[1]), float(sys.argv[2])))
"""
"""A bare process keeping the same 68 ms deadlines, doing nothing else: the machine's own
lateness, the floor under the server's."""


def prepare_database(path: Path) -> None:
    """A migrated database holding the benchmark study."""
    from server.db.engine import Database
    from server.db.migrate import upgrade
    from server.studies.service import create_study
    from server.studies.spec import ConditionSpec, StudySpec

    url = f"sqlite:///{path}"
    upgrade(url)
    spec = StudySpec(
        slug="bench",
        name="benchmark",
        condition_order="fixed",
        conditions=[
            ConditionSpec(
                name="Advice",
                env="mountain_car",
                algorithm="advice",
                interaction="advice",
                step_wait_ms=STEP_WAIT_MS,
                episodes_per_run=1000,
                runs=1,
                familiarization=False,
                countdown_s=0.0,
            )
        ],
    )
    db = Database(url)
    db.call(create_study, spec)
    db.close()


async def join(base: str, n: int) -> list[str]:
    """N participants, each moved on to the training page; their tokens."""
    tokens = []
    async with httpx.AsyncClient(base_url=base, timeout=30) as client:
        for _ in range(n):
            r = await client.post("/api/studies/bench/participants", json={"language": "en"})
            r.raise_for_status()
            token = r.json()["token"]
            headers = {"Authorization": f"Bearer {token}"}
            for page, answers in ((0, {"consent": True}), (1, {}), (2, {})):
                r = await client.post(
                    f"/api/participant/pages/{page}", json={"answers": answers}, headers=headers
                )
                r.raise_for_status()
            tokens.append(token)
    return tokens


async def drive(
    port: int, tokens: list[str], warmup: float, seconds: float, server_pid: int
) -> tuple[float, float, float, float, float]:
    """Run the pages; returns the measured window, CPU seconds, RSS growth and client CPU."""
    from server.live.sim_client import Network, OracleBehaviour, SimulatedPage

    pids = process_tree(server_pid)
    rss_idle = rss_mb(pids)
    rng = random.Random(0)
    pages = [
        SimulatedPage(
            f"ws://127.0.0.1:{port}/ws/live",
            token,
            Network(),
            OracleBehaviour("mountain_car", ("advice",), ADVICE_PROBABILITY, seed=i),
            seed=i,
        )
        for i, token in enumerate(tokens)
    ]
    for page in pages:  # spread the sessions' step phases over one step
        await page.open()
        await asyncio.sleep(rng.uniform(0, STEP_WAIT_MS / 1000 / len(pages) * 2))
    await asyncio.sleep(warmup)
    probe = await asyncio.create_subprocess_exec(
        sys.executable,
        "-c",
        PROBE,
        str(seconds),
        str(STEP_WAIT_MS / 1000),
        stdout=asyncio.subprocess.PIPE,
    )
    t0 = time.time()
    cpu0, client0 = cpu_seconds(pids), time.process_time()
    await asyncio.sleep(seconds)
    t1 = time.time()
    out, _ = await probe.communicate()
    floor = [float(x) * 1000 for x in out.split()]
    cpu1, client1 = cpu_seconds(pids), time.process_time()
    rss = rss_mb(pids)
    for page in pages:
        await page.close()
    return t0, t1, cpu1 - cpu0, rss - rss_idle, client1 - client0, floor


def measure(pipeline: str, n: int, warmup: float, seconds: float) -> Result:
    """Start a server, run N pages, read the steps back."""
    import sqlite3

    with tempfile.TemporaryDirectory() as tmp:
        db_path = Path(tmp) / "bench.db"
        prepare_database(db_path)
        port = free_port()
        env = {
            **os.environ,
            "COACHABLE_FRAME_PIPELINE": pipeline,
            "COACHABLE_SEED_DEMO": "false",
            "PYTHONPATH": str(ROOT),
        }
        server = subprocess.Popen(
            [sys.executable, "-m", "coachable", "serve", "--db", str(db_path), "--port", str(port)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            cwd=tmp,
        )
        try:
            base = f"http://127.0.0.1:{port}"
            deadline = time.time() + 60
            while True:
                try:
                    if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.time() > deadline or server.poll() is not None:
                    raise RuntimeError("the server did not start")
                time.sleep(0.2)
            tokens = asyncio.run(join(base, n))
            t0, t1, cpu, rss, client_cpu, floor = asyncio.run(
                drive(port, tokens, warmup, seconds, server.pid)
            )
        finally:
            server.send_signal(signal.SIGINT)
            try:
                server.wait(30)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()
        with sqlite3.connect(db_path) as con:
            rows = con.execute(
                "SELECT t_sent - t_due, t_shown IS NULL FROM step WHERE t_sent BETWEEN ? AND ?",
                (t0, t1),
            ).fetchall()
    late = np.array([r[0] for r in rows]) * 1000
    return Result(
        pipeline=pipeline,
        sessions=n,
        p50=float(np.percentile(late, 50)),
        p99=float(np.percentile(late, 99)),
        fps=len(rows) / (t1 - t0),
        dropped=int(sum(r[1] for r in rows)),
        frames=len(rows),
        cpu_per_session=100 * cpu / (t1 - t0) / n,
        mb_per_session=rss / n,
        client_cpu=100 * client_cpu / (t1 - t0),
        floor_p99=float(np.percentile(floor, 99)),
    )


def main() -> None:
    """Measure every pipeline at every N and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, nargs="+", default=[10, 20, 30, 40, 50])
    parser.add_argument("--seconds", type=float, default=20.0, help="measured seconds per run")
    parser.add_argument("--warmup", type=float, default=3.0)
    parser.add_argument(
        "--pipelines", nargs="+", default=["palette", "baseline"], choices=["palette", "baseline"]
    )
    parser.add_argument(
        "--keep-going",
        action="store_true",
        help="measure larger N even after a pipeline stopped holding",
    )
    args = parser.parse_args()
    print(
        f"{os.cpu_count()} cores; Mountain Car at {STEP_WAIT_MS} ms; advice at "
        f"{ADVICE_PROBABILITY:.0%} per step; {args.seconds:.0f} s measured per run"
    )
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    header = (
        f"{'pipeline':<9} {'N':>3} {'p50 ms':>7} {'p99 ms':>7} {'fps':>6} {'dropped':>7} "
        f"{'CPU %/sess':>10} {'MB/sess':>8} {'client CPU %':>12} {'floor p99':>9}  held"
    )
    print(header)
    results = []
    for pipeline in args.pipelines:
        for n in args.sessions:
            r = measure(pipeline, n, args.warmup, args.seconds)
            results.append(r)
            print(
                f"{r.pipeline:<9} {r.sessions:>3} {r.p50:7.2f} {r.p99:7.2f} {r.fps:6.0f} "
                f"{r.dropped:>7} {r.cpu_per_session:10.2f} {r.mb_per_session:8.2f} "
                f"{r.client_cpu:12.1f} {r.floor_p99:9.2f}  {'yes' if r.held else 'no'}",
                flush=True,
            )
            if not r.held and not args.keep_going:
                break
    print()
    for pipeline in args.pipelines:
        held = [r.sessions for r in results if r.pipeline == pipeline and r.held]
        print(
            f"{pipeline}: {max(held) if held else 0} sessions held "
            f"(p99 lateness <= {LATENESS_GOAL_MS:.0f} ms, no dropped frames)"
        )


if __name__ == "__main__":
    main()
