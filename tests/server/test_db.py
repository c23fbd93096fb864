"""The schema: migrations match the models, the embedded file is migrated, others are not."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta, timezone

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import create_engine, event, func, select, text
from sqlalchemy.exc import StatementError

from coachable.cli import main
from server.app import create_app
from server.db.engine import Database
from server.db.migrate import SchemaNotCurrent, head_revision, upgrade
from server.db.models import AdminAccount, Base, Study
from server.settings import Settings
from server.studies.service import create_study
from server.studies.spec import StudySpec
from tests.database import database_url
from tests.server.conftest import fast_condition


def test_migrations_at_head_match_the_models(tmp_path):
    url = database_url(tmp_path / "m.db", migrate=False)
    upgrade(url)
    engine = create_engine(url)
    with engine.connect() as connection:
        diff = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    engine.dispose()
    assert diff == []


@pytest.mark.sqlite_only
def test_the_embedded_database_is_created_migrated_and_in_wal_mode(tmp_path):
    path = tmp_path / "fresh.db"
    app = create_app(Settings(db_path=path))
    assert path.exists() and app.state.revision == head_revision()
    with app.state.db.engine.connect() as connection:
        assert connection.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert connection.execute(text("PRAGMA synchronous")).scalar() == 2  # FULL
    app.state.db.close()


def test_another_database_must_be_upgraded_on_purpose(tmp_path, capsys):
    url = database_url(tmp_path / "shared.db", migrate=False)
    with pytest.raises(SchemaNotCurrent, match="coachable db upgrade"):
        create_app(Settings(database_url=url))
    assert main(["serve", "--db", url]) == 2
    assert "coachable db upgrade" in capsys.readouterr().err
    assert main(["db", "upgrade", "--db", url]) == 0
    assert f"at revision {head_revision()}" in capsys.readouterr().out
    app = create_app(Settings(database_url=url, seed_demo=False))
    app.state.db.close()


def test_database_url_comes_from_the_environment(monkeypatch, tmp_path):
    url = f"sqlite:///{tmp_path / 'env.db'}"
    monkeypatch.setenv("DATABASE_URL", url)
    settings = Settings()
    assert settings.url == url and not settings.embedded


def test_a_stored_time_comes_back_as_the_same_instant_in_utc(tmp_path):
    db = Database(database_url(tmp_path / "times.db"))
    if db.engine.dialect.name == "postgresql":  # a server whose sessions run in another zone

        @event.listens_for(db.engine, "connect")
        def _new_york(dbapi_connection, _record):
            dbapi_connection.execute("SET TIME ZONE 'America/New_York'")

    at = datetime(2026, 3, 1, 9, 30, tzinfo=timezone(timedelta(hours=2)))  # 07:30 UTC
    db.call(lambda s: s.add(AdminAccount(username="r", password_hash="-", created_at=at)))
    back = db.call(lambda s: s.scalar(select(AdminAccount.created_at)))
    db.close()
    assert back == datetime(2026, 3, 1, 7, 30, tzinfo=UTC)
    assert back.utcoffset() == timedelta(0)


@pytest.mark.parametrize("number", [math.nan, math.inf])
def test_json_columns_refuse_what_postgresql_cannot_store(tmp_path, number):
    db = Database(database_url(tmp_path / "json.db"))
    # The study spec refuses such a number by name; the database must hold the line below it.
    condition = fast_condition().model_copy(update={"hyperparameters": {"a": {"alpha": number}}})
    spec = StudySpec(slug="nan", name="NaN", conditions=[fast_condition()])
    spec = spec.model_copy(update={"conditions": [condition]})
    refused = (StatementError, ValueError)  # SQLAlchemy wraps it on SQLite, psycopg does not
    with pytest.raises(refused, match="Out of range float values are not JSON compliant"):
        db.call(create_study, spec)
    assert db.call(lambda s: s.scalar(select(func.count(Study.id)))) == 0
    db.close()


def test_an_id_beyond_what_the_column_holds_names_no_row(tmp_path):
    db = Database(database_url(tmp_path / "ids.db"))
    db.call(create_study, StudySpec(slug="ids", name="Ids", conditions=[fast_condition()]))
    (study_id,) = db.call(lambda s: list(s.scalars(select(Study.id))))
    huge = 2**64  # past PostgreSQL's 32-bit and SQLite's 64-bit integers
    assert db.call(lambda s: s.get(Study, huge)) is None
    assert db.call(lambda s: s.scalars(select(Study.id).where(Study.id < huge)).all()) == [study_id]
    assert db.call(lambda s: s.scalars(select(Study.id).where(Study.id > huge)).all()) == []
    assert db.call(lambda s: s.get(Study, -huge)) is None
    db.close()
