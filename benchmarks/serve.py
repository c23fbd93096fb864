"""How many live sessions one machine holds: the study server under N simulated participants.

For each frame pipeline and each N, the script starts ``coachable serve`` as its own process on
a fresh SQLite file, joins N participants over HTTP and runs N simulated pages
(``server.live.sim_client``) over real WebSockets on loopback, on Mountain Car at 68 ms steps with
the thesis's oracle giving advice at 5 % per step. After a warm-up it measures for a while,
then stops everything and reads the steps back from the database.

A session is *held* when the p99 of step lateness (frame sent minus its deadline) is at most
10 ms and no frame was dropped (sent but never painted). What the machine itself allows is
measured too: a bare process keeping the same deadlines, once alone before the first server
starts and again during every measured window (*floor*); each row gives the share of steps, and of
the floor's wake-ups, later than 10 ms. The pipelines: ``palette`` (the envs'
index image as a palette PNG, the server's default) and ``baseline`` (gymnasium's ``render()`` and
Pillow's PNG at default settings), measured in the same run; ``+deflate`` after a pipeline's name
turns the WebSocket compression on (``ws_compression``, off by default). With ``--profile DIR``
py-spy samples the server's event loop in every window and a line under each row says where its
time went.

Run: ``python benchmarks/serve.py`` (defaults: N = 10 20 30 40 50, 20 s each, both pipelines).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402
import numpy as np  # noqa: E402

STEP_WAIT_MS = 68
ADVICE_PROBABILITY = 0.05
LATENESS_GOAL_MS = 10.0
PIPELINES = ("palette", "baseline", "palette+deflate", "baseline+deflate")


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
    late_share: float = math.nan
    """Percent of the steps sent more than the goal (10 ms) after their deadline."""
    floor_share: float = math.nan
    """Percent of the bare probe's wake-ups more than 10 ms late, over the same window."""
    events: int = 0
    """Feedback and advice events the pages sent in the window."""
    ack_p50: float = math.nan
    """Median time from a key press to its acknowledgement (committed), ms."""
    ack_p99: float = math.nan
    rss_samples: list[tuple[float, float]] = field(default_factory=list)
    """(seconds into the window, server RSS in MB), when sampled."""
    lost_events: int = 0
    """Events acknowledged to a page but missing from the database."""
    lost_steps: int = 0
    """Frames painted by a page whose step has no row in the database."""
    cpu_ms: dict[str, float] = field(default_factory=dict)
    """CPU milliseconds per executed step by part: the event loop (the server process's main
    thread), its other threads (the database's, the login checks'), the worker processes."""
    start_s: float = math.nan
    """Seconds from starting ``coachable serve`` (fresh database) to its first answer."""
    idle_mb: float = math.nan
    """Memory of the server and its workers before the first participant joined, MB."""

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


def _ticks(stat: Path) -> int:
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def cpu_parts(server_pid: int) -> dict[str, float]:
    """CPU seconds of the server's event loop (its main thread), its other threads and its
    child processes (the workers)."""
    tick = os.sysconf("SC_CLK_TCK")
    loop = threads = 0
    for task in Path(f"/proc/{server_pid}/task").iterdir():
        with contextlib.suppress(OSError):  # a thread that ended meanwhile
            if int(task.name) == server_pid:
                loop += _ticks(task / "stat")
            else:
                threads += _ticks(task / "stat")
    workers = sum(_ticks(Path(f"/proc/{pid}/stat")) for pid in process_tree(server_pid)[1:])
    return {"event loop": loop / tick, "threads": threads / tick, "workers": workers / tick}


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


def late_percent(late_ms: Any) -> float:
    """Percent of ``late_ms`` beyond the lateness goal."""
    late_ms = np.asarray(late_ms, dtype=float)
    return 100.0 * float(np.mean(late_ms > LATENESS_GOAL_MS)) if late_ms.size else math.nan


def machine_alone(seconds: float) -> list[float]:
    """The probe's lateness (ms) with nothing else of the benchmark running: the machine's own."""
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(seconds), str(STEP_WAIT_MS / 1000)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return [float(x) * 1000 for x in out.split()]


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
            demographics = {
                "gender": "female",
                "age": "21_29",
                "education": "bachelor",
                "rl_familiarity": "heard",
            }
            for page, answers in ((0, {"consent": True}), (1, demographics), (2, {})):
                r = await client.post(
                    f"/api/participant/pages/{page}", json={"answers": answers}, headers=headers
                )
                r.raise_for_status()
            tokens.append(token)
    return tokens


@dataclass
class Window:
    """What the pages saw over the measured window."""

    t0: float
    t1: float
    cpu: float
    parts: dict[str, float]
    """CPU seconds by part over the window (``cpu_parts``)."""
    rss_growth: float
    client_cpu: float
    floor: list[float]
    ack_ms: list[float]
    rss_samples: list[tuple[float, float]]
    acked: set[str]
    painted: list[tuple[str, int, int, int]]
    """(token, run, episode number, step) of every frame a page painted."""


async def drive(
    port: int,
    tokens: list[str],
    warmup: float,
    seconds: float,
    server_pid: int,
    sample_every: float | None = None,
    profile: Path | None = None,
) -> Window:
    """Run the pages for ``warmup`` + ``seconds``; what they saw in the measured window.

    With ``profile``, py-spy samples the server process (not its workers) over the window and
    writes its stacks there (py-spy's raw format, one stack and its count a line).
    """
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
    spy = None
    if profile is not None:
        spy = await asyncio.create_subprocess_exec(
            *py_spy(),
            "record",
            "--nonblocking",
            "--rate",
            "200",
            "--duration",
            str(int(seconds)),
            "--format",
            "raw",
            "--output",
            str(profile),
            "--pid",
            str(server_pid),
            stdout=asyncio.subprocess.DEVNULL,
            stderr=asyncio.subprocess.DEVNULL,
        )
    t0 = time.time()
    cpu0, client0 = cpu_seconds(pids), time.process_time()
    parts0 = cpu_parts(server_pid)
    samples = []
    if sample_every:
        while time.time() - t0 < seconds:
            samples.append((time.time() - t0, rss_mb(process_tree(server_pid))))
            await asyncio.sleep(min(sample_every, max(0.0, seconds - (time.time() - t0))))
    else:
        await asyncio.sleep(seconds)
    t1 = time.time()
    out, _ = await probe.communicate()
    if spy is not None:
        await spy.wait()
    floor = [float(x) * 1000 for x in out.split()]
    cpu1, client1 = cpu_seconds(pids), time.process_time()
    parts1 = cpu_parts(server_pid)
    rss = rss_mb(pids)
    await asyncio.sleep(1.0)  # acknowledgements of the last presses arrive
    for page in pages:
        await page.close()
    ack_ms = [
        (page.answered[p.id] - p.local) * 1000
        for page in pages
        for p in page.presses
        if t0 <= p.local <= t1 and p.id in page.answered
    ]
    acked = {m["id"] for page in pages for m in page.messages if m["type"] == "ack"}
    painted = [
        (page.token, int(p.header["run"]), int(p.header["episode"]), p.step)
        for page in pages
        for p in page.paints.values()
        if p.header["phase"] == "training"
    ]
    return Window(
        t0,
        t1,
        cpu1 - cpu0,
        {part: parts1[part] - parts0[part] for part in parts0},
        rss - rss_idle,
        client1 - client0,
        floor,
        ack_ms,
        samples,
        acked,
        painted,
    )


def lost_rows(db_path: Path, window: Window) -> tuple[int, int]:
    """Acknowledged events missing from the database; painted steps without a step row."""
    import sqlite3

    from server.participants.service import token_hash

    with sqlite3.connect(db_path) as con:
        stored = {r[0] for r in con.execute("SELECT client_id FROM interaction")}
        steps = set(
            con.execute(
                'SELECT p.token, r.number, e.number, s."index" FROM step s '
                "JOIN episode e ON s.episode_id = e.id JOIN training_run r ON e.run_id = r.id "
                "JOIN participant p ON r.participant_id = p.id WHERE r.kind = 'training'"
            )
        )
    # A painted frame of step k shows the state before action k: its row is written once the
    # action executes, so the last frame of each page may have none yet.
    last = {}
    for token, run, episode, step in window.painted:
        last[token] = max(last.get(token, (0, 0, -1)), (run, episode, step))
    # The database has each token's hash only (migration 0007).
    missing = [
        p for p in window.painted if p[1:] != last[p[0]] and (token_hash(p[0]), *p[1:]) not in steps
    ]
    return len(window.acked - stored), len(missing)


def measure(
    pipeline: str,
    n: int,
    warmup: float,
    seconds: float,
    sample_every: float | None = None,
    profile: Path | None = None,
) -> Result:
    """Start a server, run N pages, read the steps and events back."""
    import sqlite3

    with tempfile.TemporaryDirectory() as tmp:
        db_path = Path(tmp) / "bench.db"
        prepare_database(db_path)
        port = free_port()
        env = {
            **os.environ,
            "COACHABLE_FRAME_PIPELINE": pipeline.removesuffix("+deflate"),
            "COACHABLE_WS_COMPRESSION": str(pipeline.endswith("+deflate")).lower(),
            "COACHABLE_SEED_DEMO": "false",
            # Every page joins from this machine within seconds.
            "COACHABLE_JOINS_PER_ADDRESS": "100000",
            "COACHABLE_JOINS_PER_STUDY": "100000",
            "PYTHONPATH": str(ROOT),
        }
        started = time.time()
        server = subprocess.Popen(
            [sys.executable, "-m", "coachable", "serve", "--db", str(db_path), "--port", str(port)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            cwd=tmp,
        )
        try:
            base = f"http://127.0.0.1:{port}"
            deadline = time.time() + 120  # a loaded machine starts it slowly
            while True:
                try:
                    if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                if time.time() > deadline or server.poll() is not None:
                    raise RuntimeError("the server did not start")
                time.sleep(0.05)
            start_s = time.time() - started
            time.sleep(1.0)  # the workers finish starting
            idle_mb = rss_mb(process_tree(server.pid))
            tokens = asyncio.run(join(base, n))
            window = asyncio.run(
                drive(port, tokens, warmup, seconds, server.pid, sample_every, profile)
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
                (window.t0, window.t1),
            ).fetchall()
        lost_events, lost_steps = lost_rows(db_path, window)
    late = np.array([r[0] for r in rows]) * 1000
    t0, t1, ack = window.t0, window.t1, window.ack_ms
    return Result(
        pipeline=pipeline,
        sessions=n,
        p50=float(np.percentile(late, 50)),
        p99=float(np.percentile(late, 99)),
        fps=len(rows) / (t1 - t0),
        dropped=int(sum(r[1] for r in rows)),
        frames=len(rows),
        cpu_per_session=100 * window.cpu / (t1 - t0) / n,
        mb_per_session=window.rss_growth / n,
        client_cpu=100 * window.client_cpu / (t1 - t0),
        cpu_ms={part: 1000 * v / max(len(rows), 1) for part, v in window.parts.items()},
        start_s=start_s,
        idle_mb=idle_mb,
        floor_p99=float(np.percentile(window.floor, 99)),
        late_share=late_percent(late),
        floor_share=late_percent(window.floor),
        events=len(ack),
        ack_p50=float(np.percentile(ack, 50)) if ack else math.nan,
        ack_p99=float(np.percentile(ack, 99)) if ack else math.nan,
        rss_samples=window.rss_samples,
        lost_events=lost_events,
        lost_steps=lost_steps,
    )


def py_spy() -> list[str]:
    """The py-spy command (``pip install py-spy``, in the ``bench`` extra)."""
    found = shutil.which("py-spy") or shutil.which("py-spy", path=str(Path(sys.executable).parent))
    if found is None:
        raise SystemExit("--profile needs py-spy: pip install 'coachable[bench]'")
    return [found]


PROFILE_GROUPS = (
    ("compressing messages", ("PerMessageDeflate.encode",)),
    ("sending frames", ("RunLoop.send_frame",)),
    ("sending messages", ("Connection.send (", "Connection._send (")),
    ("clock-sync pings", ("Connection._ping_loop", "Connection.ping (")),
    ("reading the pages' messages", ("data_received", "Intake.receive")),
    ("worker calls", ("server/live/workers.py",)),
    ("the database", ("server/db/engine.py",)),
    ("HTTP", ("httptools_impl.py", "h11_impl.py")),
)
"""What the event loop's time goes to: the first group one of whose marks is in a sampled stack
takes the sample."""


def profile_summary(path: Path) -> list[tuple[str, float]]:
    """Shares of the event loop's samples by ``PROFILE_GROUPS``, idle apart. The event loop is
    the main thread: every stack that does not start in a ``threading`` thread."""
    counts: dict[str, int] = {}
    total = 0
    for line in path.read_text().splitlines():
        stack, _, n = line.rpartition(" ")
        frames = stack.split(";")
        if frames[0].startswith("Thread._bootstrap"):
            continue
        total += int(n)
        if frames[-1].startswith(("Runner.run (", "select (", "EpollSelector.select (")):
            group = "idle"
        else:
            group = next(
                (
                    name
                    for name, marks in PROFILE_GROUPS
                    if any(mark in f for f in frames for mark in marks)
                ),
                "other",
            )
        counts[group] = counts.get(group, 0) + int(n)
    return sorted(((g, 100 * c / max(total, 1)) for g, c in counts.items()), key=lambda x: -x[1])


def print_machine_alone(seconds: float) -> None:
    """The probe's lateness before any server starts: what the machine allows at best."""
    alone = machine_alone(seconds)
    print(
        f"the machine alone ({seconds:.0f} s, nothing else of the benchmark running): "
        f"p50 {np.percentile(alone, 50):.2f} ms, p99 {np.percentile(alone, 99):.2f} ms, "
        f"max {max(alone):.2f} ms, {late_percent(alone):.2f} % later than "
        f"{LATENESS_GOAL_MS:.0f} ms"
    )


def main() -> None:
    """Measure every pipeline at every N and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, nargs="+", default=[10, 20, 30, 40, 50])
    parser.add_argument("--seconds", type=float, default=20.0, help="measured seconds per run")
    parser.add_argument("--warmup", type=float, default=3.0)
    parser.add_argument(
        "--pipelines",
        nargs="+",
        default=["palette", "baseline"],
        choices=PIPELINES,
        help="frame pipelines; +deflate: with the WebSocket compression on (off by default)",
    )
    parser.add_argument(
        "--keep-going",
        action="store_true",
        help="measure larger N even after a pipeline stopped holding",
    )
    parser.add_argument(
        "--profile",
        type=Path,
        metavar="DIR",
        help="sample the server's event loop with py-spy during each window; stacks in DIR",
    )
    args = parser.parse_args()
    print(
        f"{os.cpu_count()} cores; Mountain Car at {STEP_WAIT_MS} ms; advice at "
        f"{ADVICE_PROBABILITY:.0%} per step; {args.seconds:.0f} s measured per run"
    )
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    print_machine_alone(args.seconds)
    header = (
        f"{'pipeline':<15} {'N':>3} {'p50 ms':>7} {'p99 ms':>7} {'>10 ms %':>8} {'fps':>6} "
        f"{'dropped':>7} {'CPU %/sess':>10} {'MB/sess':>8} {'client CPU %':>12} "
        f"{'floor p99':>9} {'floor >10 %':>11}  held"
    )
    print(header)
    results = []
    for pipeline in args.pipelines:
        for n in args.sessions:
            stacks = None
            if args.profile is not None:
                args.profile.mkdir(parents=True, exist_ok=True)
                stacks = args.profile / f"{pipeline}-{n}.txt"
            r = measure(pipeline, n, args.warmup, args.seconds, profile=stacks)
            results.append(r)
            print(
                f"{r.pipeline:<15} {r.sessions:>3} {r.p50:7.2f} {r.p99:7.2f} "
                f"{r.late_share:8.2f} {r.fps:6.0f} {r.dropped:>7} {r.cpu_per_session:10.2f} "
                f"{r.mb_per_session:8.2f} {r.client_cpu:12.1f} {r.floor_p99:9.2f} "
                f"{r.floor_share:11.2f}  {'yes' if r.held else 'no'}",
                flush=True,
            )
            parts = ", ".join(f"{part} {ms:.2f}" for part, ms in r.cpu_ms.items())
            print(
                f"    CPU ms per step: {parts}, total {sum(r.cpu_ms.values()):.2f}; "
                f"start-up {r.start_s:.1f} s, {r.idle_mb:.0f} MB before the first participant",
                flush=True,
            )
            if stacks is not None and stacks.exists():
                shares = ", ".join(f"{g} {share:.1f} %" for g, share in profile_summary(stacks))
                print(f"    event loop ({stacks}): {shares}", flush=True)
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
