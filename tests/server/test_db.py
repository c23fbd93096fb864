"""The schema: migrations match the models, the embedded file is migrated, others are not."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import create_engine, text

from coachable.cli import main
from server.app import create_app
from server.db.migrate import SchemaNotCurrent, head_revision, upgrade
from server.db.models import Base
from server.settings import Settings


def test_migrations_at_head_match_the_models(tmp_path):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    upgrade(url)
    engine = create_engine(url)
    with engine.connect() as connection:
        diff = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    engine.dispose()
    assert diff == []


def test_the_embedded_database_is_created_migrated_and_in_wal_mode(tmp_path):
    path = tmp_path / "fresh.db"
    app = create_app(Settings(db_path=path))
    assert path.exists() and app.state.revision == head_revision()
    with app.state.db.engine.connect() as connection:
        assert connection.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert connection.execute(text("PRAGMA synchronous")).scalar() == 2  # FULL
    app.state.db.close()


def test_another_database_must_be_upgraded_on_purpose(tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'shared.db'}"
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
