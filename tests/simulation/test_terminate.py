"""A SIGTERM to ``coachable simulate`` (a job scheduler's, or ``kill``) stops its worker
processes too, instead of leaving them to finish the jobs they were running; neither it nor a
Ctrl-C prints a traceback from them, whether they are still starting or running jobs."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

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


def simulate_command(out: Path) -> list[str]:
    """Two long SARSA runs on two worker processes."""
    return [
        sys.executable,
        "-m",
        "coachable",
        "simulate",
        str(ROOT / "experiments" / "mountain_car.toml"),
        "--out",
        str(out / "out"),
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


def started_workers(pid: int) -> set[int]:
    """The pool's worker processes, whatever they are doing."""
    found = set()
    for child in descendants(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                found.add(child)
        except OSError:
            continue
    return found


def test_sigterm_stops_the_simulation_and_its_workers(tmp_path):
    command = simulate_command(tmp_path)
    process = subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # so that a failing test can kill the workers with it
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
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 128 + signal.SIGTERM
    assert err == "coachable simulate: terminated\n"
    deadline = time.monotonic() + 10
    while any(running(pid) for pid in below) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in below if running(pid)]
    # No half-computed run was stored: a resume computes both runs.
    assert not list((tmp_path / "out").glob("runs/*/*.json"))


@pytest.mark.parametrize(
    ("name", "whom", "when"),
    [
        ("SIGINT", "group", "starting"),  # Ctrl-C while the workers import torch
        ("SIGINT", "group", "running"),
        ("SIGTERM", "parent", "starting"),
        ("SIGTERM", "group", "running"),  # a scheduler that signals every process of the job
    ],
)
def test_an_interrupted_simulation_prints_one_line(tmp_path, name, whom, when):
    sig = getattr(signal, name)
    process = subprocess.Popen(
        simulate_command(tmp_path),
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    try:
        deadline = time.monotonic() + 120
        ready = started_workers if when == "starting" else busy_workers
        while len(ready(process.pid)) < (1 if when == "starting" else 2):
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.05)
        if when == "starting":
            time.sleep(0.5)  # into the worker's imports
        below = descendants(process.pid)
        if whom == "group":
            os.killpg(process.pid, sig)
        else:
            os.kill(process.pid, sig)
        _, err = process.communicate(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
    how = "interrupted" if sig == signal.SIGINT else "terminated"
    assert err == f"coachable simulate: {how}\n"
    assert process.returncode == 128 + sig
    deadline = time.monotonic() + 10
    while any(running(pid) for pid in below) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in below if running(pid)]
