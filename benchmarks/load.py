"""The study server under load: how many participants it holds, how fast it acknowledges them,
and whether a long run grows its memory or loses a row.

Each measurement starts ``coachable serve`` as its own process on a fresh SQLite file and runs N
simulated participants (``server.live.sim_client``) over real WebSockets on loopback: Mountain
Car at 68 ms steps, the thesis's oracle advising at 5 % per step (the machinery is
``benchmarks/serve.py``'s). Reported per N: step lateness p50 / p99, whether the sessions are
*held* (p99 ≤ 10 ms, no dropped frame; *floor p99* is a bare process keeping the same
deadlines, what the machine itself allows), the time from a key press to its acknowledgement p50 /
p99 (an ack is sent only after the event is committed), CPU and memory per session, and rows
lost (acknowledged events missing from the database, painted steps without a row).

``--soak SECONDS`` runs one N for a long time instead, sampling the server's memory, and reports
its growth over the second half of the run (the first half holds the warm-up of caches and
allocator pools).

Run: ``python benchmarks/load.py`` (N = 10 20 30 40 50, 20 s each) or
``python benchmarks/load.py --sessions 20 --soak 600``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from serve import (  # noqa: E402
    LATENESS_GOAL_MS,
    STEP_WAIT_MS,
    Result,
    measure,
    print_machine_alone,
)


def growth_mb_per_min(samples: list[tuple[float, float]]) -> float:
    """The least-squares slope of RSS over the second half of the samples, MB per minute."""
    half = samples[len(samples) // 2 :]
    if len(half) < 2:
        return float("nan")
    n = len(half)
    mt = sum(t for t, _ in half) / n
    mr = sum(r for _, r in half) / n
    var = sum((t - mt) ** 2 for t, _ in half)
    cov = sum((t - mt) * (r - mr) for t, r in half)
    return 60.0 * cov / var if var else float("nan")


def soak(sessions: int, seconds: float, sample_every: float = 10.0) -> Result:
    """``sessions`` participants for ``seconds``, memory sampled every ``sample_every`` s."""
    return measure("palette", sessions, 5.0, seconds, sample_every=sample_every)


def row(r: Result) -> str:
    """One line of the table."""
    return (
        f"{r.sessions:>3} {r.p50:7.2f} {r.p99:7.2f} {r.late_share:8.2f} "
        f"{'yes' if r.held else 'no':>4} "
        f"{r.events:>6} {r.ack_p50:8.1f} {r.ack_p99:8.1f} {r.cpu_per_session:10.2f} "
        f"{r.mb_per_session:8.2f} {r.lost_events:>11} {r.lost_steps:>10} {r.floor_p99:9.2f} "
        f"{r.floor_share:11.2f}"
    )


HEADER = (
    f"{'N':>3} {'p50 ms':>7} {'p99 ms':>7} {'>10 ms %':>8} {'held':>4} {'events':>6} "
    f"{'ack p50':>8} {'ack p99':>8} {'CPU %/sess':>10} {'MB/sess':>8} {'lost events':>11} "
    f"{'lost steps':>10} {'floor p99':>9} {'floor >10 %':>11}"
)


def main() -> None:
    """Measure at every N (or soak at one) and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sessions", type=int, nargs="+", default=[10, 20, 30, 40, 50])
    parser.add_argument("--seconds", type=float, default=20.0, help="measured seconds per N")
    parser.add_argument("--warmup", type=float, default=3.0)
    parser.add_argument(
        "--soak", type=float, metavar="SECONDS", help="one long run at the first N instead"
    )
    parser.add_argument(
        "--keep-going", action="store_true", help="go on to larger N after one is not held"
    )
    args = parser.parse_args()
    print(
        f"{os.cpu_count()} cores; Mountain Car at {STEP_WAIT_MS} ms; load average at start "
        f"{os.getloadavg()[0]:.2f}"
    )
    if args.soak:
        r = soak(args.sessions[0], args.soak)
        print(HEADER)
        print(row(r))
        first, last = r.rss_samples[0][1], r.rss_samples[-1][1]
        print(
            f"server RSS {first:.0f} MB -> {last:.0f} MB over {args.soak:.0f} s; growth over "
            f"the second half {growth_mb_per_min(r.rss_samples):+.2f} MB/min"
        )
        return
    print_machine_alone(args.seconds)
    print(HEADER)
    held = 0
    for n in args.sessions:
        r = measure("palette", n, args.warmup, args.seconds)
        print(row(r), flush=True)
        if r.held:
            held = max(held, n)
        elif not args.keep_going:
            break
    print(f"\n{held} sessions held (p99 lateness <= {LATENESS_GOAL_MS:.0f} ms, no dropped frames)")


if __name__ == "__main__":
    main()
