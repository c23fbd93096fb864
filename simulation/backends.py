"""Where jobs run: a process pool on this machine's cores, or Ray (local or a cluster).

Both backends call the same :func:`simulation.runner.run_job` on the same ``Job`` and yield its
``RunResult`` as soon as it is done, in whatever order jobs finish; a job's numbers depend on its
seeds only, so the backends give identical results. While jobs run, each finished training
episode is reported through a queue to ``on_episode`` (the progress bar).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from simulation.runner import Job, RunResult, run_job

BACKENDS = ("local", "ray")
JobFunction = Callable[..., RunResult]
"""``function(job, progress)``: :func:`simulation.runner.run_job` or one with its signature."""
EpisodeCallback = Callable[[int], None]
POLL = 0.25
"""Seconds between two looks at the progress queue while jobs run."""


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class _Direct:
    """A progress 'queue' for jobs run in this process: reports go straight to the callback."""

    def __init__(self, on_episode: EpisodeCallback | None) -> None:
        self.on_episode = on_episode

    def put(self, item: int) -> None:
        if self.on_episode is not None:
            self.on_episode(item)


def _drain(progress: Any, on_episode: EpisodeCallback | None) -> None:
    """Pass the reports waiting in ``progress`` (this process is its only reader) on."""
    while not progress.empty():
        item = progress.get()
        if on_episode is not None:
            on_episode(item)


def run_local(
    jobs: Sequence[Job],
    workers: int | None = None,
    function: JobFunction = run_job,
    on_episode: EpisodeCallback | None = None,
) -> Iterator[RunResult]:
    """Run ``jobs`` in a pool of ``workers`` processes (1: in this process), yield as done."""
    workers = min(workers or default_workers(), max(len(jobs), 1))
    if workers <= 1:
        direct = _Direct(on_episode)
        for job in jobs:
            yield function(job, direct)
        return
    # Fresh interpreters rather than forks: torch and Ray do not survive a fork reliably.
    context = multiprocessing.get_context("spawn")
    # Each put is written at once (no feeder thread), so every report is there before the
    # result of its job.
    progress = context.SimpleQueue()
    pool = ProcessPoolExecutor(
        workers, mp_context=context, initializer=_keep_progress, initargs=(progress,)
    )
    try:
        # The workers are started by the first submits; they ignore Ctrl-C, which reaches the
        # whole process group, and are stopped by this process instead.
        with _children_ignore_interrupts():
            pending = {pool.submit(_run_in_worker, function, job) for job in jobs}
        while pending:
            done, pending = wait(pending, timeout=POLL, return_when=FIRST_COMPLETED)
            _drain(progress, on_episode)
            for future in done:
                yield future.result()
    except BaseException:
        # Interrupted, or the caller stopped taking results: the jobs still running are
        # stopped rather than awaited (their runs are computed again on resume).
        _stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        progress.close()


_progress: Any = None
"""The progress queue of a pool's worker process (set by :func:`_keep_progress`)."""


def _keep_progress(progress: Any) -> None:
    global _progress
    _progress = progress


def _run_in_worker(function: JobFunction, job: Job) -> RunResult:
    return function(job, _progress)


@contextlib.contextmanager
def _children_ignore_interrupts() -> Iterator[None]:
    """Processes started inside ignore SIGINT from their first instruction on.

    A spawned interpreter inherits an ignored signal through exec (and Python leaves an ignored
    SIGINT ignored), so a Ctrl-C while a worker imports torch prints no traceback from it. This
    process holds SIGINT blocked meanwhile: a Ctrl-C that arrives then is delivered afterwards
    (Linux never discards a blocked signal, ignored or not), not lost.
    """
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "pthread_sigmask"
    ):  # signals are set by the main thread only; Windows has no signal masks
        yield
        return
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued jobs and terminate the processes running the others."""
    terminate = getattr(pool, "terminate_workers", None)  # Python 3.14
    if terminate is not None:
        terminate()
        return
    # Taken before the shutdown, which forgets them.
    processes = list((pool._processes or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=5)


class _EpisodeCounter:
    """A Ray actor that adds up the episodes the tasks report until the driver takes them."""

    def __init__(self) -> None:
        self.count = 0

    def add(self, n: int) -> None:
        self.count += n

    def take(self) -> int:
        count, self.count = self.count, 0
        return count


class _RayProgress:
    """The progress a Ray task reports to: each report is sent without waiting for an answer."""

    def __init__(self, counter: Any) -> None:
        self.counter = counter

    def put(self, item: int) -> None:
        self.counter.add.remote(item)


def _runtime_env(address: str | None) -> dict[str, Any] | None:
    if address is None:
        return None
    # A cluster's nodes get this checkout's code, so that every node runs the same version.
    import agents
    import envs
    import simulation

    return {"py_modules": [agents, envs, simulation]}


def run_ray(
    jobs: Sequence[Job],
    workers: int | None = None,
    address: str | None = None,
    function: JobFunction = run_job,
    on_episode: EpisodeCallback | None = None,
) -> Iterator[RunResult]:
    """Run ``jobs`` as Ray tasks, yield as done.

    Without ``address`` a local Ray with ``workers`` CPUs is started (and stopped afterwards);
    with one, the cluster at ``address`` is joined. A Ray already initialised by the caller is
    used as it is and left running.
    """
    try:
        import ray
    except ImportError:
        raise ValueError(
            "the ray backend needs Ray; install the ray extra from the checkout: "
            ".venv/bin/pip install -e '.[ray]'"
        ) from None
    started = not ray.is_initialized()
    if started:
        options: dict[str, Any] = {
            "address": address,
            "include_dashboard": False,
            "log_to_driver": False,
        }
        if address is None:
            options["num_cpus"] = workers or default_workers()
        runtime_env = _runtime_env(address)
        if runtime_env is not None:
            options["runtime_env"] = runtime_env
        ray.init(**options)
    try:
        counter = ray.remote(num_cpus=0)(_EpisodeCounter).remote()
        progress = _RayProgress(counter)
        task = ray.remote(num_cpus=1, max_retries=2)(function)
        pending = [task.remote(job, progress) for job in jobs]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=POLL)
                reported = ray.get(counter.take.remote())
                if reported and on_episode is not None:
                    on_episode(reported)
                for ref in done:
                    yield ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref)
            ray.kill(counter)
    finally:
        if started:
            ray.shutdown()


def run_jobs(
    jobs: Sequence[Job],
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    function: JobFunction = run_job,
    on_episode: EpisodeCallback | None = None,
) -> Iterator[RunResult]:
    """Run ``jobs`` on ``backend`` ("local" or "ray"), yield each result as it is done."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    if backend == "local":
        if address is not None:
            raise ValueError("--address needs --backend ray")
        return run_local(jobs, workers, function, on_episode)
    return run_ray(jobs, workers, address, function, on_episode)
