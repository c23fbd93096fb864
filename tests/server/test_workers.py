"""The worker pool: requests in order, errors to the caller, a dead worker replaced."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from agents.agent import FusionAgent
from server.live.condition import LiveCondition
from server.live.worker_api import RunHandle, RunSpec
from server.live.workers import WorkerError, WorkerPool


def test_requests_are_served_in_order_and_a_dead_worker_is_replaced():
    async def scenario():
        pool = WorkerPool(1)
        await pool.start()
        try:
            worker = await pool.assign("a")
            run = RunHandle(worker, "a")
            spec = RunSpec(LiveCondition.of("mountain_car", "advice", "advice"))
            # Sent back to back without awaiting: the worker applies them in this order.
            opened = run.open(spec)
            started = run.start(3, 0.0, 0.0)
            advanced = run.advance([], 0.068, 0.068)
            await opened
            frame, step = await started, await advanced
            assert frame.step == 0 and frame.png.startswith(b"\x89PNG")
            assert step.step.index == 0 and step.frame.step == 1
            with pytest.raises(WorkerError, match="KeyError"):
                await RunHandle(worker, "unknown").start(0, 0.0, 0.0)
            agent = FusionAgent.load(await run.save())  # the worker goes on
            assert agent.name == "advice" and agent.episodes == 0
            os.kill(worker.pid, signal.SIGKILL)
            with pytest.raises(WorkerError):
                await run.advance([], 0.136, 0.136)
            pool.release("a")
            fresh = await pool.assign("b")
            assert fresh.alive and fresh.pid != worker.pid
        finally:
            await pool.close()

    asyncio.run(scenario())


WORKER_LEFT_BEHIND = """
import multiprocessing, pickle, socket, struct, sys
from server.live.condition import LiveCondition
from server.live.worker_api import RunSpec
from server.live.workers import worker_main

if __name__ == "__main__":
    ours, theirs = socket.socketpair()
    worker = multiprocessing.get_context("spawn").Process(target=worker_main, args=(theirs,))
    worker.start()
    theirs.close()
    header = ours.recv(4)
    ours.recv(struct.unpack(">I", header)[0])  # ready
    spec = RunSpec(LiveCondition.of("mountain_car", "tamer", "feedback"))
    request = pickle.dumps((1, "open", "a", (spec,)))
    ours.sendall(struct.pack(">I", len(request)) + request)
    ours.close()  # the server stops while the worker builds the run
    worker.join(60)
    sys.exit(worker.exitcode)
"""


def test_a_worker_whose_server_went_away_mid_request_exits_quietly(tmp_path):
    script = tmp_path / "left_behind.py"
    script.write_text(WORKER_LEFT_BEHIND)
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run(
        [sys.executable, str(script)],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(root)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr
