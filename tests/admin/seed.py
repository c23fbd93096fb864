"""A finished two-condition study written straight into the database, with known numbers."""

from __future__ import annotations

import random
from datetime import UTC, datetime, timedelta
from typing import Any

from server.db.models import (
    Episode,
    Evaluation,
    Interaction,
    Participant,
    QuestionnaireResponse,
    Step,
    Study,
    TrainingRun,
)
from server.participants.service import token_hash
from tests.server.conftest import add_study, fast_condition

PARTICIPANTS = 5
RUNS = 3
EPISODES = 4
START = datetime(2026, 1, 5, 10, 0, tzinfo=UTC)


def seed_study(db: Any, slug: str = "results", seed: int = 7) -> None:
    """Advice and TAMER, 5 participants × 3 tries × 4 episodes; one TAMER run ends early."""
    add_study(
        db,
        slug,
        fast_condition(name="Advice", episodes_per_run=EPISODES, runs=RUNS),
        fast_condition(
            name="TAMER",
            algorithm="tamer",
            interaction="feedback",
            hyperparameters={"f": {"alpha": 0.05}},
            episodes_per_run=EPISODES,
            runs=RUNS,
        ),
    )
    db.call(_fill, slug, random.Random(seed))


def _fill(session: Any, slug: str, rng: random.Random) -> None:
    study = session.query(Study).filter_by(slug=slug).one()
    for p in range(PARTICIPANTS):
        participant = Participant(
            study_id=study.id,
            token_hash=token_hash(f"{slug}-token-{p}"),
            code=f"{slug[:4].upper()}{p:04d}",
            condition_order=[0, 1],
            progress=9,
        )
        session.add(participant)
        session.flush()
        for name, answers in (
            ("demographics", {"age": "21-29" if p % 2 else "30-39"}),
            ("final", {"better": "advice" if p < 4 else "feedback"}),
        ):
            session.add(
                QuestionnaireResponse(
                    participant_id=participant.id,
                    page=len(answers) + (name == "final"),
                    name=name,
                    answers=answers,
                )
            )
        for condition in study.conditions:
            for number in range(1, RUNS + 1):
                early = condition.position == 1 and p == 0 and number == 2
                _run(session, participant, condition, number, early, rng)


def _run(session: Any, participant: Any, condition: Any, number: int, early: bool, rng: Any):
    started = START + timedelta(minutes=10 * number + 40 * condition.position)
    run = TrainingRun(
        participant_id=participant.id,
        condition_id=condition.id,
        kind="training",
        number=number,
        seed=number,
        config={},
        status="finished_early" if early else "completed",
        episodes_done=2 if early else EPISODES,
        started_at=started,
        ended_at=started + timedelta(seconds=60 + 10 * condition.position + number),
    )
    session.add(run)
    session.flush()
    for k in range(2 if early else EPISODES):
        ret = -200.0 + rng.randint(0, 120) + 15 * k + 20 * (condition.position == 0)
        episode = Episode(
            run_id=run.id,
            index=k,
            number=k + 1,
            seed=k,
            outcome="truncated",
            ret=ret,
            steps=3,
            counted=True,
        )
        session.add(episode)
        session.flush()
        for i in range(3):
            session.add(
                Step(
                    episode_id=episode.id,
                    index=i,
                    observation=[-0.5 + i / 10, 0.0],
                    planned=i,
                    executed=i,
                    reward=-1.0,
                    terminated=False,
                    truncated=i == 2,
                    weights={},
                    t_planned=i,
                    t_due=i,
                    t_sent=i,
                    t_executed=i,
                )
            )
        for j in range(rng.randint(0, 6) + (EPISODES - k)):
            feedback = condition.interaction == "feedback"
            session.add(
                Interaction(
                    run_id=run.id,
                    episode_id=episode.id,
                    client_id=f"{k}-{j}",
                    kind="feedback" if feedback else "advice",
                    value=(1 if j % 3 else -1) if feedback else None,
                    action=None if feedback else j % 3,
                    step=j % 3,
                    t_browser=j,
                    t_server=j,
                    t_received=j,
                    accepted=True,
                    credited=[],
                )
            )
        # A refused event is stored but never counted.
        session.add(
            Interaction(
                run_id=run.id,
                episode_id=episode.id,
                client_id=f"{k}-refused",
                kind="advice",
                action=0,
                step=0,
                t_browser=0,
                t_server=0,
                t_received=0,
                accepted=False,
                reason="interaction limit",
                credited=[],
            )
        )
    if early:
        session.add(
            Evaluation(
                run_id=run.id,
                episodes=4,
                status="done",
                returns=[-120.0, -110.0, -130.0, -100.0],
                successes=[True, True, False, True],
            )
        )
