"""The worker pool: requests in order, errors to the caller, a dead worker replaced."""

from __future__ import annotations

import asyncio
import os
import signal

import pytest

from server.live.agent_host import HostSpec
from server.live.workers import WorkerError, WorkerPool


def test_requests_are_served_in_order_and_a_dead_worker_is_replaced():
    async def scenario():
        pool = WorkerPool(1)
        await pool.start()
        try:
            worker = await pool.assign("a")
            spec = HostSpec(env="mountain_car", algorithm="advice", kinds=("advice",))
            # Sent back to back without awaiting: the worker applies them in this order.
            opened = worker.call("open", "a", spec=spec)
            started = worker.call("start", "a", seed=3, t=0.0, t_show=0.0)
            advanced = worker.call("advance", "a", shown=[], t=0.068, t_show=0.068)
            await opened
            frame, step = await started, await advanced
            assert frame["step"] == 0 and frame["png"].startswith(b"\x89PNG")
            assert step["step"]["index"] == 0 and step["frame"]["step"] == 1
            with pytest.raises(WorkerError, match="KeyError"):
                await worker.call("start", "unknown", seed=0, t=0.0, t_show=0.0)
            assert (await worker.call("save", "a"))[:1] == b"\x80"  # the worker goes on
            os.kill(worker.pid, signal.SIGKILL)
            with pytest.raises(WorkerError):
                await worker.call("advance", "a", shown=[], t=0.136, t_show=0.136)
            pool.release("a")
            fresh = await pool.assign("b")
            assert fresh.alive and fresh.pid != worker.pid
        finally:
            await pool.close()

    asyncio.run(scenario())
