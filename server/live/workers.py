"""Worker processes that host the live sessions' envs and agents, one pool per server.

Python's GIL would serialise stepping, learning and PNG encoding of all sessions on one core,
so they run in a few processes (one per core by default), each hosting many sessions. A session
stays on its worker for its lifetime (its agent lives there) and is placed on the worker with
the fewest sessions. The event loop talks to each worker over a socket pair with
length-prefixed pickles of the dataclasses in ``server.live.worker_api``: a request is written
at once, without awaiting, so requests reach a worker in exactly the order the session issued
them (an interaction that arrived before a deadline is applied before that step executes); the
answer resolves a future.
"""

from __future__ import annotations

import asyncio
import gc
import itertools
import logging
import multiprocessing
import pickle
import signal
import socket
import struct
from collections.abc import Callable, Iterator
from typing import Any

log = logging.getLogger(__name__)

_HEADER = struct.Struct(">I")
_OPS = {
    "start",
    "interact",
    "advance",
    "reshow",
    "abort",
    "summary",
    "save",
    "ask",
    "answer",
    "withdraw",
}
"""The ``AgentHost`` methods a request may call (besides ``open`` and ``close``)."""


class WorkerError(RuntimeError):
    """A request failed in its worker, or the worker is gone."""


# -- inside the worker process -------------------------------------------------------------------


def _recv(sock: socket.socket) -> Any:
    header = _recv_exactly(sock, _HEADER.size)
    if header is None:
        return None
    (n,) = _HEADER.unpack(header)
    body = _recv_exactly(sock, n)
    return None if body is None else pickle.loads(body)


def _recv_exactly(sock: socket.socket, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = sock.recv(min(left, 1 << 20))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _send(sock: socket.socket, message: Any) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    sock.sendall(_HEADER.pack(len(data)) + data)


def worker_main(sock: socket.socket) -> None:
    """Serve requests until the server closes the socket."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C stops the server, which stops us.
    from agents import checkpoint  # noqa: F401 - torch, for the first checkpoint's save
    from agents.registry import LEARNERS, learner_classes
    from server.live.agent_host import AgentHost

    # The heavy imports happen here, once, before the first session: imported on first use,
    # the deep learners and the checkpoint format (torch, seconds) would stall every session
    # of this worker at the first episode's end.
    for channel in LEARNERS:
        learner_classes(channel)
    gc.collect()
    gc.freeze()  # as in the server process: no full collection walks the imported modules
    hosts: dict[str, AgentHost] = {}
    try:
        _send(sock, (0, True, "ready"))
        _serve(sock, hosts)
    except (BrokenPipeError, ConnectionResetError):
        pass  # the server went away (it stopped, or was killed): nothing to answer any more
    finally:
        sock.close()


def _serve(sock: socket.socket, hosts: dict[str, Any]) -> None:
    """Answer each request in turn until the server closes its end."""
    from server.live.agent_host import AgentHost

    while (message := _recv(sock)) is not None:
        request_id, op, key, args = message
        try:
            if op == "open":
                hosts[key] = AgentHost(*args)
                result = None
            elif op == "close":
                result = hosts.pop(key, None) is not None
            elif op in _OPS:
                result = getattr(hosts[key], op)(*args)
            else:
                raise ValueError(f"unknown operation {op!r}")
            reply = (request_id, True, result)
        except Exception as err:  # the session that asked gets the error, the worker goes on
            reply = (request_id, False, f"{type(err).__name__}: {err}")
        _send(sock, reply)


# -- on the event loop ---------------------------------------------------------------------------


class Worker:
    """One worker process and the futures of its outstanding requests."""

    def __init__(self, index: int, on_exit: Callable[[Worker], None] | None = None) -> None:
        self.index = index
        self.on_exit = on_exit
        """Called once if the process stops while in service (not when closed)."""
        self.sessions: set[str] = set()
        self.alive = False
        self.process: multiprocessing.process.BaseProcess | None = None
        self._closing = False
        self._ids: Iterator[int] = itertools.count(1)
        self._pending: dict[int, asyncio.Future[Any]] = {}
        self._ready: asyncio.Future[Any] | None = None
        self._writer: asyncio.StreamWriter | None = None
        self._reading: asyncio.Task[None] | None = None

    async def start(self, context: multiprocessing.context.BaseContext) -> None:
        """Spawn the process and wait until it has imported everything."""
        ours, theirs = socket.socketpair()
        self.process = context.Process(  # type: ignore[attr-defined]
            target=worker_main, args=(theirs,), name=f"coachable-worker-{self.index}", daemon=True
        )
        self.process.start()
        theirs.close()
        self._reader, self._writer = await asyncio.open_connection(sock=ours)
        self._ready = asyncio.get_running_loop().create_future()
        self._pending[0] = self._ready
        self._reading = asyncio.create_task(self._read(), name=f"worker-{self.index}-reader")
        await self._ready
        self.alive = True

    @property
    def pid(self) -> int | None:
        """The worker's process id."""
        return None if self.process is None else self.process.pid

    def call(self, op: str, key: str, *args: Any) -> asyncio.Future[Any]:
        """Send a request now; the future resolves with its result (or WorkerError)."""
        future: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        if not self.alive:
            future.set_exception(WorkerError(f"worker {self.index} is not running"))
            return future
        request_id = next(self._ids)
        self._pending[request_id] = future
        data = pickle.dumps((request_id, op, key, args), protocol=pickle.HIGHEST_PROTOCOL)
        self._writer.write(_HEADER.pack(len(data)) + data)
        return future

    async def _read(self) -> None:
        try:
            while True:
                (n,) = _HEADER.unpack(await self._reader.readexactly(_HEADER.size))
                request_id, ok, result = pickle.loads(await self._reader.readexactly(n))
                future = self._pending.pop(request_id, None)
                if future is None or future.done():
                    continue
                if ok:
                    future.set_result(result)
                else:
                    future.set_exception(WorkerError(result))
        except (asyncio.IncompleteReadError, ConnectionError):
            pass
        finally:
            in_service, self.alive = self.alive, False
            for future in self._pending.values():
                if not future.done():
                    future.set_exception(
                        WorkerError(f"worker process {self.index} (pid {self.pid}) stopped")
                    )
            self._pending.clear()
            if in_service and not self._closing and self.on_exit is not None:
                self.on_exit(self)

    async def close(self) -> None:
        """Close the socket (the worker then exits) and reap the process."""
        self._closing = True
        self.alive = False
        if self._writer is not None:
            self._writer.close()
        if self.process is not None and self.process.pid is not None:
            await asyncio.to_thread(self.process.join, 5.0)
            if self.process.is_alive():
                self.process.terminate()
                await asyncio.to_thread(self.process.join, 5.0)
        if self._reading is not None:
            self._reading.cancel()


class WorkerPool:
    """A fixed number of worker processes; each session is placed on the least busy one.

    A worker that dies (a crash, the kernel's OOM killer) fails only the sessions placed on it;
    a replacement process starts at once in its slot, and their pages resume on reload.
    """

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"a worker pool needs at least one worker, got {size}")
        self.size = size
        self.workers: list[Worker] = []
        self.replaced = 0
        """Workers started in place of one that died."""
        self._context = multiprocessing.get_context("spawn")
        self._placement: dict[str, Worker] = {}
        self._replacing: dict[int, asyncio.Task[None]] = {}
        self._closing = False

    def _new(self, index: int) -> Worker:
        return Worker(index, on_exit=self._lost)

    async def start(self) -> None:
        """Start every worker (they import in parallel)."""
        self.workers = [self._new(i) for i in range(self.size)]
        await asyncio.gather(*(w.start(self._context) for w in self.workers))

    def _lost(self, worker: Worker) -> None:
        if self._closing:
            return
        log.error(
            "worker process %d (pid %s) stopped; its %d sessions end",
            worker.index,
            worker.pid,
            len(worker.sessions),
        )
        self._replacement(worker.index)

    def _replacement(self, index: int) -> asyncio.Task[None]:
        """The task that puts a fresh worker in slot ``index`` (one at a time per slot)."""
        task = self._replacing.get(index)
        if task is None or task.done():
            task = asyncio.create_task(self._replace(index), name=f"worker-{index}-replace")
            self._replacing[index] = task
        return task

    async def _replace(self, index: int) -> None:
        dead = self.workers[index]
        if dead.alive:
            return
        await dead.close()  # reap the process
        fresh = self._new(index)
        try:
            await fresh.start(self._context)
        except Exception:
            log.exception("a replacement for worker process %d did not start", index)
            await fresh.close()
            return
        if self._closing:
            await fresh.close()
            return
        self.workers[index] = fresh
        self.replaced += 1
        log.info("worker process %d replaced (pid %s)", index, fresh.pid)

    async def assign(self, key: str) -> Worker:
        """The worker that hosts session ``key`` from now on."""
        placed = self._placement.get(key)
        if placed is not None and placed.alive:
            return placed
        if placed is not None:
            placed.sessions.discard(key)
        if not any(w.alive for w in self.workers):
            await asyncio.gather(*(self._replacement(w.index) for w in self.workers))
        alive = [w for w in self.workers if w.alive]
        if not alive:
            raise WorkerError("no worker process is running")
        worker = min(alive, key=lambda w: len(w.sessions))
        worker.sessions.add(key)
        self._placement[key] = worker
        return worker

    def worker_of(self, key: str) -> Worker | None:
        """The worker session ``key`` was placed on, if any."""
        return self._placement.get(key)

    def release(self, key: str) -> None:
        """Session ``key`` is over; its worker forgets it."""
        worker = self._placement.pop(key, None)
        if worker is not None:
            worker.sessions.discard(key)
            if worker.alive:
                # Nobody waits for the answer; a failure only means the worker is gone.
                worker.call("close", key).add_done_callback(lambda f: f.exception())

    @property
    def pids(self) -> list[int]:
        """The worker processes' ids (for the benchmark's CPU and memory figures)."""
        return [w.pid for w in self.workers if w.pid is not None]

    async def close(self) -> None:
        """Stop every worker (and any replacement still starting)."""
        self._closing = True
        replacing = [t for t in self._replacing.values() if not t.done()]
        for task in replacing:
            task.cancel()
        await asyncio.gather(*replacing, return_exceptions=True)
        await asyncio.gather(*(w.close() for w in self.workers), return_exceptions=True)
