"""The evaluation worker: one low-priority process that plays the queued evaluations in order.

The live sessions' frames must not wait for an evaluation, so evaluations run in a process of
their own at a lower CPU priority (``os.nice``), one at a time. The server's task claims the
oldest pending row, hands the job to the process over a pipe, and writes the returns it
reports every ``PROGRESS_EVERY`` episodes, so a researcher sees how far it is. If the process
dies mid-evaluation the row is marked failed with the reason (and can be retried); the next
evaluation gets a fresh process. The process is started on the first job, not before.

``run_pending`` plays pending evaluations in the calling process (``coachable evaluate``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import os
import signal
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from server.db.engine import Database
from server.evaluation.play import PROGRESS_EVERY, play
from server.evaluation.queue import (
    EvaluationJob,
    claim_next,
    fail_evaluation,
    finish_evaluation,
    record_progress,
    requeue,
    requeue_running,
)

log = logging.getLogger(__name__)

NICE = 10
"""How much lower than the server the evaluation process runs (``os.nice``)."""

POLL_INTERVAL = 30.0
"""Seconds between two looks for pending evaluations while there are none (the server's
``evaluation_poll``): the live server wakes the worker when one of its runs ends and the results
page when an evaluation is retried; the poll finds what another process queued."""


def evaluation_main(conn: Connection, every: int) -> None:
    """Play each job the server sends; report progress, the result or the error."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C stops the server, which stops us.
    with contextlib.suppress(OSError):
        os.nice(NICE)
    conn.send(("ready", os.getpid()))
    while True:
        try:
            job = conn.recv()
        except EOFError:
            break
        if job is None:
            break
        try:
            result = play(job, lambda r, s: conn.send(("progress", r, s)), every)
            conn.send(("done", result.returns, result.success))
        except Exception as err:  # the job fails, the process serves the next one
            conn.send(("error", f"{type(err).__name__}: {err}"))
    conn.close()


def exit_reason(exitcode: int | None) -> str:
    """How a process ended, in words."""
    if exitcode is None:
        return "it stopped answering"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"it was killed by {name}"
    return f"it exited with code {exitcode}"


class EvaluationProcess:
    """The worker process and the server's end of its pipe."""

    def __init__(self, every: int) -> None:
        context = multiprocessing.get_context("spawn")
        self.conn, theirs = context.Pipe()
        self.process = context.Process(
            target=evaluation_main, args=(theirs, every), name="coachable-evaluation", daemon=True
        )
        self.process.start()
        theirs.close()

    @property
    def pid(self) -> int | None:
        """The process id."""
        return self.process.pid

    async def receive(self) -> tuple[Any, ...]:
        """The next message; EOFError when the process is gone."""
        return await asyncio.to_thread(self.conn.recv)

    def send(self, job: EvaluationJob) -> None:
        """Hand the process a job."""
        self.conn.send(job)

    async def stop(self) -> None:
        """End the process at once (a running evaluation is abandoned) and reap it."""
        if self.process.is_alive():
            self.process.terminate()
        await asyncio.to_thread(self.process.join, 10.0)
        if self.process.is_alive():
            self.process.kill()
            await asyncio.to_thread(self.process.join, 10.0)
        self.conn.close()


class EvaluationWorker:
    """The server's evaluation task: claims pending rows in order and plays them in the process."""

    def __init__(
        self, db: Database, poll_interval: float = POLL_INTERVAL, every: int = PROGRESS_EVERY
    ) -> None:
        self.db = db
        self.poll_interval = poll_interval
        self.every = every
        self.process: EvaluationProcess | None = None
        self.current: EvaluationJob | None = None
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        """Put evaluations a stopped server left running back in the queue; start serving."""
        requeued = await self.db.run(requeue_running)
        if requeued:
            log.info("%d evaluations left running are pending again", requeued)
        self._task = asyncio.create_task(self._serve(), name="evaluations")

    def wake(self) -> None:
        """Look for pending evaluations now rather than at the next poll."""
        self._wake.set()

    async def _serve(self) -> None:
        while True:
            try:
                job = await self.db.run(claim_next)
                if job is not None:
                    await self._evaluate(job)
                    continue
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("the evaluation queue failed; trying again")
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), self.poll_interval)

    async def _ready(self) -> EvaluationProcess:
        if self.process is None:
            process = EvaluationProcess(self.every)
            try:
                await process.receive()  # "ready": every import is done
            except EOFError:
                await process.stop()
                raise
            self.process = process
        return self.process

    async def _evaluate(self, job: EvaluationJob) -> None:
        self.current = job
        process: EvaluationProcess | None = None
        try:
            process = await self._ready()
            process.send(job)
            while True:
                kind, *rest = await process.receive()
                if kind == "progress":
                    await self.db.run(record_progress, job.id, *rest)
                elif kind == "done":
                    await self.db.run(finish_evaluation, job.id, *rest)
                    return
                else:
                    await self.db.run(fail_evaluation, job.id, rest[0])
                    return
        except (EOFError, OSError):
            exitcode = None
            if process is not None:
                await asyncio.to_thread(process.process.join, 5.0)
                exitcode = process.process.exitcode
                await process.stop()
            self.process = None
            reason = exit_reason(exitcode)
            log.error("evaluation %d failed: the evaluation process stopped: %s", job.id, reason)
            await self.db.run(
                fail_evaluation,
                job.id,
                f"the evaluation process stopped during the evaluation ({reason}); "
                "retry it from the results page or with `coachable evaluate --retry-failed`",
            )
        except Exception as err:
            log.exception("evaluation %d failed", job.id)
            if self.process is not None:
                # It may still be playing the job: its messages must not reach the next one.
                await self.process.stop()
                self.process = None
            await self.db.run(fail_evaluation, job.id, f"{type(err).__name__}: {err}")
        finally:
            self.current = None

    async def close(self) -> None:
        """Stop the task and the process; an evaluation in progress goes back to pending."""
        job = self.current
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._task
        if self.process is not None:
            await self.process.stop()
            self.process = None
        if job is not None:
            await self.db.run(requeue, job.id)


def run_pending(
    db: Database,
    study_id: int | None = None,
    on_episodes: Callable[[EvaluationJob, int], None] | None = None,
    every: int = PROGRESS_EVERY,
) -> dict[str, int]:
    """Play pending evaluations here, oldest first, until none is left; counts by outcome.

    ``on_episodes(job, n)`` hears of each episode played (for a progress bar); the returns so
    far are written every ``every`` episodes, as the server's worker writes them.
    """
    outcome = {"done": 0, "failed": 0}
    while (job := db.call(claim_next, study_id)) is not None:
        played = 0

        def report(returns: list[float], successes: list[bool | None], job=job) -> None:
            nonlocal played
            if len(returns) % every == 0:
                db.call(record_progress, job.id, returns, successes)
            if on_episodes is not None:
                on_episodes(job, len(returns) - played)
            played = len(returns)

        try:
            result = play(job, report, every=1)
        except KeyboardInterrupt:
            db.call(requeue, job.id)
            raise
        except Exception as err:
            db.call(fail_evaluation, job.id, f"{type(err).__name__}: {err}")
            outcome["failed"] += 1
            continue
        db.call(finish_evaluation, job.id, result.returns, result.success)
        if on_episodes is not None:
            on_episodes(job, job.episodes - played)
        outcome["done"] += 1
    return outcome
