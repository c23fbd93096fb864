"""Exports contain every row of the study, and only the study's."""

from __future__ import annotations

import csv
import io
import json
import re
import zipfile
from datetime import UTC, datetime

import numpy as np
import pytest
from sqlalchemy import DateTime, select, text

from agents.episode import Episode as Play
from agents.episode import run_episode
from agents.registry import make_agent
from coachable.cli import main
from envs import make_env
from envs.teachers import make_oracle
from envs.teachers.oracle_teacher import make_teacher
from server.db.models import (
    Condition,
    Episode,
    Participant,
    Step,
    Study,
    TrainingRun,
    UTCDateTime,
)
from server.export.minari import dataset_ids, minari_format, name_part
from server.export.tables import TABLE_MODELS
from server.participants.service import token_hash
from server.studies.service import get_study
from tests.admin.conftest import make_app
from tests.admin.seed import EPISODES, PARTICIPANTS, RUNS, seed_study
from tests.database import database_arg
from tests.server.conftest import add_study, fast_condition

TABLES = {
    "participants": "SELECT count(*) FROM participant",
    "questionnaire_responses": "SELECT count(*) FROM questionnaire_response",
    "runs": "SELECT count(*) FROM training_run",
    "episodes": "SELECT count(*) FROM episode",
    "steps": "SELECT count(*) FROM step",
    "interactions": "SELECT count(*) FROM interaction",
    "evaluations": "SELECT count(*) FROM evaluation",
}


def counts_in_db(db):
    return {name: db.call(lambda s, q=q: s.execute(text(q)).scalar()) for name, q in TABLES.items()}


def test_zip_from_the_dashboard_holds_every_row(app, admin_client):
    seed_study(app.state.db)
    expected = counts_in_db(app.state.db)
    # 5 participants × 2 conditions × 3 tries = 30 runs; one of them stopped after 2 of 4 episodes.
    assert expected["runs"] == 2 * PARTICIPANTS * RUNS
    assert expected["episodes"] == 2 * PARTICIPANTS * RUNS * EPISODES - 2
    assert expected["steps"] == 3 * expected["episodes"]
    response = admin_client.get("/admin/studies/results/export.zip")
    assert response.status_code == 200 and response.headers["content-type"] == "application/zip"
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    for name, count in expected.items():
        with archive.open(f"results/{name}.csv") as f:
            table = list(csv.DictReader(io.TextIOWrapper(f, "utf-8")))
        assert len(table) == count, name
        assert len(json.loads(archive.read(f"results/{name}.json"))) == count, name
    evaluation_episodes = json.loads(archive.read("results/evaluation_episodes.json"))
    assert [e["return"] for e in evaluation_episodes] == [-120.0, -110.0, -130.0, -100.0]
    assert [e["episode"] for e in evaluation_episodes] == [1, 2, 3, 4]
    answers = json.loads(archive.read("results/questionnaire_answers.json"))
    assert len(answers) == 2 * PARTICIPANTS
    participants = json.loads(archive.read("results/participants.json"))
    assert all("token" not in p for p in participants), "tokens are secrets"
    steps = list(csv.DictReader(io.StringIO(archive.read("results/steps.csv").decode())))
    assert json.loads(steps[1]["observation"]) == [-0.4, 0.0]


def test_export_command_writes_only_the_study(tmp_path, capsys):
    app = make_app(tmp_path / "export.db")
    seed_study(app.state.db, "first", seed=1)
    seed_study(app.state.db, "second", seed=2)
    app.state.db.close()
    out = tmp_path / "out"
    assert (
        main(["export", "second", "--out", str(out), "--db", database_arg(tmp_path / "export.db")])
        == 0
    )
    assert "30 runs" in capsys.readouterr().out
    runs = json.loads((out / "runs.json").read_text())
    assert len(runs) == 2 * PARTICIPANTS * RUNS
    episodes = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(episodes) == 2 * PARTICIPANTS * RUNS * EPISODES - 2
    assert {int(e["run_id"]) for e in episodes} == {r["id"] for r in runs}
    assert (
        main(["export", "missing", "--out", str(out), "--db", database_arg(tmp_path / "export.db")])
        == 2
    )


# -- Minari ------------------------------------------------------------------------------------

PLAYED = "played"
RESET_AFTER = 30
"""Steps after which the second participant resets their first TAMER episode."""


def play_study(db) -> None:
    """Two participants, each one run of two Mountain Car episodes per condition, played by
    the episode loop with the oracle and stored as the live server stores them."""
    add_study(
        db,
        PLAYED,
        fast_condition(name="Advice"),
        fast_condition(name="TAMER", algorithm="tamer", interaction="feedback", hyperparameters={}),
    )

    def fill(session):
        study = get_study(session, PLAYED)
        for p in range(2):
            participant = Participant(
                study_id=study.id,
                token_hash=token_hash(f"played-{p}"),
                code=f"PLAY{p:04d}",
                condition_order=[0, 1],
            )
            session.add(participant)
            session.flush()
            for condition in study.conditions:
                env = make_env("mountain_car")
                agent = make_agent(condition.algorithm, env, seed=p)
                teacher = make_teacher(
                    make_oracle("mountain_car"), condition.interaction, 0.5, seed=p
                )
                run = TrainingRun(
                    participant_id=participant.id,
                    condition_id=condition.id,
                    kind="training",
                    number=1,
                    seed=p,
                    config={},
                    status="completed",
                )
                session.add(run)
                session.flush()
                for index in range(2):
                    play = Play(env, agent, kinds=(condition.interaction,))
                    seed = 100 * p + index
                    if p == 1 and index == 0 and condition.position == 1:
                        play.start(0.0, seed=seed)
                        for k in range(RESET_AFTER):
                            play.show(k * 0.1)
                            play.advance((k + 1) * 0.1)
                        play.abort("reset")
                    else:
                        run_episode(play, teacher, step_wait=0.1, seed=seed)
                    episode = Episode(
                        run_id=run.id,
                        index=index,
                        number=index + 1,
                        seed=seed,
                        outcome=play.outcome,
                        ret=play.ret,
                        steps=len(play.steps),
                        success=play.success,
                        counted=play.outcome != "reset",
                        reset=play.outcome == "reset",
                    )
                    session.add(episode)
                    session.flush()
                    for record in play.steps:
                        session.add(
                            Step(
                                episode_id=episode.id,
                                index=record.step,
                                observation=np.asarray(record.state, dtype=float).tolist(),
                                planned=record.planned,
                                executed=record.executed,
                                reward=record.reward,
                                terminated=record.terminated,
                                truncated=record.truncated,
                                t_planned=record.t_planned,
                                t_due=record.t_planned,
                                t_sent=record.t_planned,
                                t_executed=record.t_executed,
                            )
                        )

    db.call(fill)


def stored_episodes(db, condition: str) -> list[tuple[Episode, list[Step]]]:
    """The condition's episodes in run and play order, each with its steps."""

    def load(session):
        query = (
            select(Episode)
            .join(TrainingRun, TrainingRun.id == Episode.run_id)
            .join(Condition, Condition.id == TrainingRun.condition_id)
            .join(Study, Study.id == Condition.study_id)
            .where(Study.slug == PLAYED, Condition.name == condition)
            .order_by(TrainingRun.id, Episode.index)
        )
        return [
            (
                e,
                list(
                    session.scalars(
                        select(Step).where(Step.episode_id == e.id).order_by(Step.index)
                    )
                ),
            )
            for e in session.scalars(query)
        ]

    return db.call(load)


def test_minari_datasets_hold_every_stored_step(tmp_path, monkeypatch, capsys):
    minari_format()  # fails saying what to install when Minari cannot write here
    path = tmp_path / "minari.db"
    app = make_app(path)
    play_study(app.state.db)
    advice = stored_episodes(app.state.db, "Advice")
    tamer = stored_episodes(app.state.db, "TAMER")
    app.state.db.close()
    out = tmp_path / "out"
    assert main(["export", PLAYED, "--out", str(out), "--minari", "--db", database_arg(path)]) == 0
    printed = capsys.readouterr().out
    assert "coachable/played-advice-v0: 4 episodes" in printed
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(out / "minari"))
    dataset = minari.load_dataset("coachable/played-advice-v0")
    assert dataset.total_episodes == len(advice) == 4
    assert dataset.total_steps == sum(len(steps) for _, steps in advice)
    assert dataset.env_spec.id == "coachable/MountainCar-v0"
    first, (episode, steps) = dataset[0], advice[0]
    assert first.actions.tolist() == [s.executed for s in steps]
    assert first.rewards.tolist() == [s.reward for s in steps]
    assert np.allclose(first.observations[:-1], [s.observation for s in steps])
    assert first.terminations.tolist() == [s.terminated for s in steps]
    assert first.truncations.tolist() == [s.truncated for s in steps]
    # The final state is not stored: replaying the seed and the actions recovers it.
    env = make_env("mountain_car")
    state, _ = env.reset(seed=episode.seed)
    for s in steps:
        state, *_ = env.step(s.executed)
    assert np.array_equal(first.observations[-1], state)
    (metadata,) = dataset.storage.get_episode_metadata([0])
    assert metadata["participant"] == "PLAY0000" and metadata["seed"] == episode.seed
    assert (metadata["run"], metadata["episode"], metadata["outcome"]) == (1, 1, episode.outcome)
    assert metadata["final_observation"] == "replayed"

    feedback = minari.load_dataset("coachable/played-tamer-v0")
    assert feedback.total_episodes == 4
    assert feedback.total_steps == sum(len(steps) for _, steps in tamer)
    reset = next(i for i, (e, _) in enumerate(tamer) if e.outcome == "reset")
    cut = feedback[reset]
    assert len(cut) == RESET_AFTER and not cut.terminations.any()
    assert cut.truncations.tolist() == [False] * (RESET_AFTER - 1) + [True], "cut short"
    (metadata,) = feedback.storage.get_episode_metadata([reset])
    assert (metadata["participant"], metadata["outcome"]) == ("PLAY0001", "reset")


def test_minari_zip_from_the_dashboard(app, admin_client, tmp_path):
    minari_format()
    seed_study(app.state.db)
    response = admin_client.get("/admin/studies/results/minari.zip")
    assert response.status_code == 200 and response.headers["content-type"] == "application/zip"
    zipfile.ZipFile(io.BytesIO(response.content)).extractall(tmp_path)
    import minari

    folder = tmp_path / "results-minari"
    assert (
        "coachable/results-tamer-v0: 58 episodes, 174 steps" in (folder / "README.txt").read_text()
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(folder))
        dataset = minari.load_dataset("coachable/results-advice-v0")
        assert (dataset.total_episodes, dataset.total_steps) == (60, 180)
        (metadata,) = dataset.storage.get_episode_metadata([0])
    # The seeded steps are made up, so a replay cannot retrace them: the last one is repeated.
    assert metadata["final_observation"] == "repeated"
    assert dataset[0].observations[-1].tolist() == dataset[0].observations[-2].tolist()
    assert admin_client.get("/admin/studies/missing/minari.zip").status_code == 404


def test_without_minari_the_export_says_how_to_install_it(app, admin_client, monkeypatch, tmp_path):
    seed_study(app.state.db)
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "minari" else real(name, *a)
    )
    response = admin_client.get("/admin/studies/results/minari.zip")
    assert response.status_code == 503
    assert "pip install 'coachable[minari]'" in response.json()["detail"]
    db = database_arg(tmp_path / "coachable.db")
    out = tmp_path / "nothing"
    assert main(["export", "results", "--out", str(out), "--minari", "--db", db]) == 2
    assert not out.exists(), "nothing is written when the Minari part cannot be"


def test_dataset_ids_follow_minari_naming(app):
    add_study(app.state.db, "ids", fast_condition(name="TAMER AB"), fast_condition(name="tamer-ab"))
    study = app.state.db.call(get_study, "ids")
    ids = list(app.state.db.call(lambda s: dataset_ids(s.merge(study))).values())
    assert ids == ["coachable/ids-1-tamer-ab-v0", "coachable/ids-2-tamer-ab-v0"]
    assert name_part("Advice CS (fast)") == "advice-cs-fast"
    from minari.dataset.minari_dataset import parse_dataset_id

    assert parse_dataset_id(ids[0]) == ("coachable", "ids-1-tamer-ab", 0)


ISO_DATE = re.compile(r"\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}")
"""What an ISO 8601 time looks like, which no cell of the export may hold."""


def test_every_time_of_every_table_is_unix_seconds_under_a_unix_name(app, admin_client):
    seed_study(app.state.db)
    archive = zipfile.ZipFile(
        io.BytesIO(admin_client.get("/admin/studies/results/export.zip").content)
    )
    readme = archive.read("results/README.md").decode()
    assert "seconds since the Unix epoch" in readme and "`_unix`" in readme
    now = datetime.now(UTC).timestamp()
    checked: dict[str, int] = {}
    for name, model in TABLE_MODELS.items():
        times = {
            c.name
            for c in model.__table__.columns
            if isinstance(c.type, DateTime | UTCDateTime) or c.name.startswith("t_")
        }
        table = json.loads(archive.read(f"results/{name}.json"))
        with archive.open(f"results/{name}.csv") as f:
            reader = csv.DictReader(io.TextIOWrapper(f, "utf-8"))
            header, csv_rows = list(reader.fieldnames or []), list(reader)
        assert not times & set(header), f"{name}: a time under its database name"
        assert {t + "_unix" for t in times} <= set(header), name
        assert {h for h in header if h.endswith("_unix")} == {t + "_unix" for t in times}, name
        for row, csv_row in zip(table, csv_rows, strict=True):
            for column in (t + "_unix" for t in times):
                value = row[column]
                if value is None:
                    assert csv_row[column] == ""
                    continue
                assert isinstance(value, float), (name, column, value)
                if not column.startswith("t_"):  # a wall-clock time of the seed: today
                    assert 1.5e9 < value < now + 86_400, (name, column, value)
                assert float(csv_row[column]) == value, "the CSV keeps every digit"
                checked[name] = checked.get(name, 0) + 1
            for cell in csv_row.values():
                assert not ISO_DATE.match(cell), (name, cell)
    assert {"studies", "participants", "runs", "steps", "interactions"} <= set(checked)

    # Sub-millisecond precision: the database's values exactly, a run's microseconds too.
    db = app.state.db
    run = db.call(lambda s: s.scalars(select(TrainingRun).order_by(TrainingRun.id)).first())
    step = db.call(lambda s: s.scalars(select(Step).order_by(Step.id)).first())
    runs = json.loads(archive.read("results/runs.json"))
    steps = json.loads(archive.read("results/steps.json"))
    assert runs[0]["started_at_unix"] == run.started_at.timestamp()
    assert steps[0]["t_sent_unix"] == step.t_sent
