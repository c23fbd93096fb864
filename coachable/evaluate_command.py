"""``coachable evaluate [--study SLUG]``: play the pending evaluations of the learned models.

The server evaluates each training run's model in the background; a server that was down
leaves its evaluations pending (or running), and this command plays them here with a progress
bar. Run it while no server uses the database: evaluations a server left running are played
again from the start.
"""

from __future__ import annotations

import argparse

from coachable.plurals import counted
from coachable.serve_command import add_database_option, settings_from, study_database


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``coachable evaluate``."""
    parser.add_argument("--study", default=None, help="only this study's evaluations (its slug)")
    parser.add_argument(
        "--retry-failed", action="store_true", help="queue failed evaluations again first"
    )
    add_database_option(parser)


def run(args: argparse.Namespace) -> int:
    """Play every pending evaluation, oldest first; prints how many were done and failed."""
    from tqdm import tqdm

    from server.analysis.data import study_by_slug
    from server.evaluation.queue import pending_jobs, requeue_running, retry_failed
    from server.evaluation.worker import run_pending

    with study_database(settings_from(args)) as db:
        study_id = None
        if args.study is not None:
            study = db.call(study_by_slug, args.study)
            if study is None:
                raise ValueError(f"study: no study called {args.study!r}")
            study_id = study.id
        requeued = db.call(requeue_running, study_id)
        retried = db.call(retry_failed, study_id) if args.retry_failed else 0
        jobs = db.call(pending_jobs, study_id)
        if requeued or retried:
            print(f"queued again: {requeued} left running, {retried} failed")
        with tqdm(total=sum(n for _, n in jobs), unit="episode", desc="evaluating") as bar:
            outcome = run_pending(db, study_id, on_episodes=lambda _job, n: bar.update(n))
    print(f"evaluated {counted(outcome['done'], 'runs')}, {outcome['failed']} failed")
    return 1 if outcome["failed"] else 0
