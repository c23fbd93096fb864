"""Latency correction: feedback is credited to what was on screen when the key was pressed."""

from __future__ import annotations

import asyncio

from agents.credit import uniform_credit
from server.live.sim_client import Network, OracleBehaviour, SimulatedPage
from tests.server.conftest import add_study, fast_condition, join_training
from tests.server.test_live import run_rows

MIN_REACT, MAX_REACT = 0.2, 0.9


def credit_on(intervals: list[tuple[int, float, float | None]], t: float) -> dict[int, float]:
    """Uniform credit of feedback at ``t`` over (step, start, end) intervals (end None: now)."""
    shown = [
        (step, start, t if end is None else end) for step, start, end in intervals if start <= t
    ]
    if not shown:
        return {}
    weights = uniform_credit([(a, b) for _, a, b in shown], t, MIN_REACT, MAX_REACT)
    return {step: float(w) for (step, _, _), w in zip(shown, weights, strict=True) if w > 0}


def timeline(starts: dict[int, float]) -> list[tuple[int, float, float | None]]:
    """Each step on screen from its start until the next step's start."""
    steps = sorted(starts)
    return [
        (s, starts[s], starts[steps[i + 1]] if i + 1 < len(steps) else None)
        for i, s in enumerate(steps)
    ]


def distance(a: dict[int, float], b: dict[int, float]) -> float:
    """Total variation distance between two credit assignments."""
    return 0.5 * sum(abs(a.get(k, 0.0) - b.get(k, 0.0)) for k in set(a) | set(b))


def trained(
    live_server,
    slug: str,
    networks: list[Network],
    probability: float,
    reaction: tuple[float, float] = (MIN_REACT, MAX_REACT),
    seed: int = 0,
):
    """Each network's page trains the study's condition to its end, pressing the oracle's
    feedback on a painted frame with ``probability`` after a ``reaction`` delay; the pages
    and their tokens."""
    tokens = [join_training(live_server.url, slug) for _ in networks]

    async def scenario():
        pages = [
            SimulatedPage(
                live_server.ws_url,
                token,
                network,
                OracleBehaviour(
                    "mountain_car",
                    ("feedback",),
                    probability,
                    reaction=reaction,
                    seed=seed + i,
                ),
                seed=seed + i,
            )
            for i, (token, network) in enumerate(zip(tokens, networks, strict=True))
        ]
        for page in pages:
            await page.open()
        for page in pages:
            await page.wait_type("training_end", timeout=120)
            await page.close()
        return pages

    return asyncio.run(scenario()), tokens


def test_corrected_credit_goes_to_the_steps_on_screen_at_the_key_press(live_server):
    tamer = fast_condition(
        name="TAMER",
        algorithm="tamer",
        interaction="feedback",
        step_wait_ms=68,
        episodes_per_run=1,
        hyperparameters={
            "f": {"alpha": 0.05},
            "credit": {"rule": "uniform", "min_react": MIN_REACT, "max_react": MAX_REACT},
        },
    )
    add_study(live_server.db, "latency", tamer)
    networks = [
        Network(offset=5.0, delay=0.05, jitter=0.01),
        Network(offset=-5.0, delay=0.2, jitter=0.02, drift_ppm=50.0),
    ]
    pages, tokens = trained(live_server, "latency", networks, 0.5)
    corrected = by_receipt = total = 0
    for page, token in zip(pages, tokens, strict=True):
        runs, episodes, steps, events = run_rows(live_server.db, token)
        (episode,) = episodes[runs[0].id]
        # The truth, on the browser's clock: when each step was first painted.
        painted: dict[int, float] = {}
        for paint in sorted(page.paints.values(), key=lambda p: p.seq):
            painted.setdefault(paint.step, paint.t)
        sent = {s.index: s.t_sent for s in steps[episode.id]}
        presses = {p.id: p for p in page.presses}
        for event in events:
            if not event.accepted:
                continue  # pressed after the episode ended
            press = presses[event.client_id]
            truth = credit_on(timeline(painted), press.t)
            server = {int(s): w for s, w in event.credited}
            receipt = credit_on(timeline(sent), event.t_received)
            receipt_step = max(s for s, t in sent.items() if t <= event.t_received)
            total += 1
            corrected += event.step == press.step and distance(server, truth) <= 0.02
            by_receipt += receipt_step == press.step and distance(receipt, truth) <= 0.02
    print(
        f"\nfeedback events: {total}; credited as on screen at the key press: "
        f"corrected {corrected} ({corrected / total:.1%}), "
        f"by receive time {by_receipt} ({by_receipt / total:.1%})"
    )
    assert total >= 60
    assert corrected >= 0.99 * total
    assert by_receipt <= 0.2 * total
