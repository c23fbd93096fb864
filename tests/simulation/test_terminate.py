"""A SIGTERM to ``coachable simulate`` (a job scheduler's, or ``kill``) stops its worker
processes too, instead of leaving them to finish the jobs they were running."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def descendants(pid: int) -> set[int]:
    """The processes below ``pid`` (Linux /proc)."""
    found: set[int] = set()
    todo = [pid]
    while todo:
        parent = todo.pop()
        try:
            children = Path(f"/proc/{parent}/task/{parent}/children").read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            found.add(child)
            todo.append(child)
    return found


def running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def busy_workers(pid: int) -> set[int]:
    """The pool's worker processes (spawned interpreters) that are using the CPU."""
    workers = set()
    for child in descendants(pid):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            ticks = sum(map(int, Path(f"/proc/{child}/stat").read_text().split()[13:15]))
        except OSError:
            continue
        if b"spawn_main" in cmdline and ticks > 100:  # past their imports, into a job
            workers.add(child)
    return workers


def test_sigterm_stops_the_simulation_and_its_workers(tmp_path):
    command = [
        sys.executable,
        "-m",
        "coachable",
        "simulate",
        str(ROOT / "experiments" / "mountain_car.toml"),
        "--out",
        str(tmp_path / "out"),
        "--runs",
        "2",
        "--episodes",
        "5000",
        "--algorithms",
        "SARSA",
        "--workers",
        "2",
        "--quiet",
    ]
    process = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 120
        while len(busy_workers(process.pid)) < 2:
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the workers never started their jobs"
            time.sleep(0.2)
        below = descendants(process.pid)
        os.kill(process.pid, signal.SIGTERM)  # the parent only, as a scheduler may
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 128 + signal.SIGTERM
    assert "coachable simulate: terminated" in err
    deadline = time.monotonic() + 10
    while any(running(pid) for pid in below) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in below if running(pid)]
    # No half-computed run was stored: a resume computes both runs.
    assert not list((tmp_path / "out").glob("runs/*/*.json"))
