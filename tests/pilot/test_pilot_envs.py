"""``coachable pilot`` on gymnasium envs: the simulated participant makes the condition's env as
the server does (env_kwargs and env_study included) and is taught by the condition's oracle.

A study of a CartPole condition taught by the policy oracle (``cartpole_policy:balance``) and a
MountainCarContinuous condition taught by the thesis's Mountain Car oracle mapped onto the
three throttles is piloted through its real flow; every episode's steps and the teacher's
interactions are stored, the participant is marked pilot. A condition on an env without an
oracle is refused before any participant joins, with what to add to the study file.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from coachable.cli import main
from server.admin.accounts import create_admin
from server.admin.design import spec_of_study
from server.app import create_app
from server.db.engine import Database
from server.db.models import Condition, Episode, Interaction, Participant, Step, TrainingRun
from server.participants.service import create_participant, participant_pages
from server.pilot.service import training_teaching
from server.settings import Settings
from server.studies.service import create_study, get_study
from server.studies.spec import ConditionSpec, StudySpec
from tests.admin.conftest import PASSWORD, USERNAME, form_csrf, log_in
from tests.database import database_arg, database_settings

SLUG = "pilot-envs"
FAST = {
    "episodes_per_run": 2,
    "runs": 1,
    "familiarization": False,
    "countdown_s": 0.1,
    "interaction_limit": None,
    "step_wait_ms": 30,
}


def cartpole() -> ConditionSpec:
    """TAMER on CartPole, judged by the hand-written balancing policy."""
    return ConditionSpec(
        name="CartPole",
        env="CartPole-v1",
        env_kwargs={"sutton_barto_reward": True},  # 0 per step, -1 when the pole falls
        env_study={"max_steps": 60, "success": "truncated"},
        oracle="envs.teachers.cartpole_policy:balance",
        algorithm="tamer",
        interaction="feedback",
        # The untrained pole falls in about 20 steps; at 100 ms a step the teacher's judgements
        # (one frame in ten, 0.3-0.8 s after it) land in the episode they were made in.
        **{**FAST, "episodes_per_run": 4, "step_wait_ms": 100},
    )


def mountain_car_continuous() -> ConditionSpec:
    """Advice on MountainCarContinuous's three throttles, from the Mountain Car oracle."""
    return ConditionSpec(
        name="Throttle",
        env="MountainCarContinuous-v0",
        env_study={"discretize": 3, "dimensions": ["throttle"], "max_steps": 100},
        oracle="mountain_car",
        oracle_actions=[[-1.0], [0.0], [1.0]],
        algorithm="advice",
        interaction="advice",
        hyperparameters={"a": {"alpha": 0.05}},
        # The oracle advises on one frame in twenty: 200 frames give about ten advice.
        **{**FAST, "step_wait_ms": 20},
    )


def study(*conditions: ConditionSpec, slug: str = SLUG) -> StudySpec:
    """A study of ``conditions`` in fixed order, its runs not evaluated."""
    return StudySpec(
        slug=slug,
        name=slug,
        condition_order="fixed",
        evaluation={"episodes": 0},
        conditions=list(conditions),
    )


@pytest.fixture
def db(tmp_path: Path):
    path = tmp_path / "coachable.db"
    assert main(["db", "upgrade", "--db", database_arg(path)]) == 0
    database = Database(Settings(**database_settings(path)).url)
    database.path = path
    yield database
    database.close()


def test_a_pilot_teaches_cartpole_and_a_discretised_throttle_with_the_conditions_oracles(db):
    db.call(create_study, study(cartpole(), mountain_car_continuous()))
    argv = ["pilot", SLUG, "--participants", "1", "--db", database_arg(db.path)]
    assert main(argv) == 0

    def stored(session):
        participant = session.scalar(select(Participant))
        rows = {}
        for condition in get_study(session, SLUG).conditions:
            runs = session.scalars(
                select(TrainingRun).where(TrainingRun.condition_id == condition.id)
            ).all()
            episodes = [
                e for r in runs for e in session.scalars(select(Episode).filter_by(run_id=r.id))
            ]
            steps = {
                e.id: session.scalars(
                    select(Step).filter_by(episode_id=e.id).order_by(Step.index)
                ).all()
                for e in episodes
            }
            interactions = [
                i for r in runs for i in session.scalars(select(Interaction).filter_by(run_id=r.id))
            ]
            rows[condition.name] = (runs, episodes, steps, interactions)
        return participant.pilot, participant.finished_at is not None, rows

    pilot, finished, rows = db.call(stored)
    assert pilot and finished
    for name, dimensions, kind in (("CartPole", 4, "feedback"), ("Throttle", 2, "advice")):
        runs, episodes, steps, interactions = rows[name]
        assert [r.status for r in runs] == ["completed"], name
        assert len(episodes) == (4 if name == "CartPole" else 2), name
        for episode in episodes:
            # Every step the episode took is stored, in order, with the env's own observation.
            assert 0 < episode.steps <= 100, name
            assert [s.index for s in steps[episode.id]] == list(range(episode.steps)), name
            assert all(len(s.observation) == dimensions for s in steps[episode.id]), name
        assert interactions and {i.kind for i in interactions} == {kind}, name
        accepted = [i for i in interactions if i.accepted]
        print(name, "steps", [e.steps for e in episodes], "interactions", len(interactions))
        assert sum(getattr(e, kind) for e in episodes) == len(accepted), name
    # The balancing policy judges CartPole's planned actions; the Mountain Car oracle's advice
    # is one of the three throttles.
    assert {i.value for i in rows["CartPole"][3]} <= {-1, 1}
    assert {i.action for i in rows["Throttle"][3]} <= {0, 1, 2}
    # Each judgement is stored against a step of its episode (the one on screen at the press).
    # Whether it agrees with the policy on that step is left to tests/envs/test_policy_oracle.py:
    # the page judged the frame it painted a reaction time earlier, and a handful of presses on a
    # falling pole agree with a later step's plan about as often as not.
    for i in rows["CartPole"][3]:
        assert any(s.index == i.step for s in rows["CartPole"][2][i.episode_id])


def test_the_pilot_makes_the_env_from_the_conditions_row(db):
    db.call(create_study, study(cartpole()))

    def teaching(session):
        participant, token = create_participant(session, get_study(session, SLUG))
        pages = participant_pages(participant)
        participant.progress = next(i for i, p in enumerate(pages) if p.kind == "training")
        session.flush()
        return training_teaching(session, token)

    got = db.call(teaching)
    assert got.env == cartpole().env_spec  # env_kwargs and env_study as the file gave them
    assert got.env.kwargs == {"sutton_barto_reward": True}
    assert (got.oracle, got.oracle_actions) == ("envs.teachers.cartpole_policy:balance", None)
    # The study read back from the database (to edit or copy it) keeps its oracles.
    again = db.call(lambda s: spec_of_study(get_study(s, SLUG)))
    assert again.conditions[0].oracle == "envs.teachers.cartpole_policy:balance"


def test_a_pilot_of_an_env_without_an_oracle_says_what_to_add(db, capsys):
    bare = ConditionSpec(
        name="Bare",
        env="CartPole-v1",
        algorithm="tamer",
        interaction="feedback",
        **FAST,
    )
    db.call(create_study, study(mountain_car_continuous(), bare))
    argv = ["pilot", SLUG, "--participants", "1", "--db", database_arg(db.path)]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert "conditions[1] (Bare): CartPole-v1 has no oracle of its own" in error
    assert 'add oracle = "module:callable"' in error
    assert db.call(lambda s: s.scalar(select(Participant))) is None  # nobody joined

    # The dashboard's "pilot with simulated participants" says the same and starts nothing.
    db.call(create_admin, USERNAME, PASSWORD)
    app = create_app(Settings(**database_settings(db.path), seed_demo=False, workers=1))
    try:
        client = TestClient(app)
        assert log_in(client).status_code == 303
        csrf = form_csrf(client.get(f"/admin/studies/{SLUG}/pilots").text)
        refused = client.post(
            f"/admin/studies/{SLUG}/pilots",
            data={"participants": "1", "csrf_token": csrf},
            follow_redirects=False,
        )
        assert refused.status_code == 422
        assert "conditions[1] (Bare): CartPole-v1 has no oracle" in refused.text
        assert client.get(f"/api/admin/studies/{SLUG}/pilots").json()["progress"] is None
    finally:
        app.state.db.close()


@pytest.mark.parametrize(
    ("fields", "says"),
    [
        ({"oracle": "envs.teachers.cartpole_policy:nope"}, "oracle: 'envs.teachers"),
        ({"oracle": "no_such_module:policy"}, "oracle: cannot import 'no_such_module'"),
        ({"oracle_actions": [[-1.0], [1.0]]}, "oracle_actions: maps an oracle's actions"),
        (
            {"oracle": "mountain_car", "oracle_actions": [[-1.0], [0.0], [1.0]]},
            "oracle: mountain_car names continuous actions, but the env's actions are discrete",
        ),
    ],
)
def test_a_bad_oracle_is_refused_when_the_study_is_read(fields, says):
    with pytest.raises(ValueError, match="validation error") as caught:
        ConditionSpec(
            name="c", env="CartPole-v1", algorithm="tamer", interaction="feedback", **fields
        )
    assert says in str(caught.value)


def test_the_throttle_template_names_its_oracle():
    from server.admin.design import spec_from_toml, templates

    (advice,) = spec_from_toml(templates()["mountain-car-continuous"]).conditions
    row = Condition(id=1, position=0, **advice.resolved())
    assert (row.oracle, row.oracle_actions) == ("mountain_car", [[-1.0], [0.0], [1.0]])
