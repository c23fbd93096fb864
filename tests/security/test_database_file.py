"""The SQLite file: private to the server's user, and a withdrawal leaves no trace in its bytes."""

from __future__ import annotations

import hashlib
import os
import sqlite3
import stat
from pathlib import Path

import pytest
from alembic import command
from fastapi.testclient import TestClient
from sqlalchemy import select, text, update

from server.app import create_app
from server.db.migrate import alembic_config, upgrade
from server.db.models import Participant, QuestionnaireResponse
from server.participants.service import create_participant
from server.settings import Settings
from server.studies.service import get_study
from tests.admin.conftest import form_csrf, log_in, make_app
from tests.database import database_settings
from tests.server.conftest import add_study, fast_condition

pytestmark = pytest.mark.sqlite_only

CODE = "ZQXJ7KWV"
ANSWER = "Marker-of-a-withdrawn-answer-4417"
PID = "Marker-of-a-withdrawn-pid-9931"


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def side_files(db_path: Path) -> list[Path]:
    """The database file, its WAL and its shared memory."""
    return [db_path.with_name(db_path.name + suffix) for suffix in ("", "-wal", "-shm")]


def test_a_new_database_and_its_wal_and_shm_are_readable_by_the_owner_only(tmp_path):
    old = os.umask(0o022)  # what a login shell has: files 0644 unless the server says otherwise
    try:
        app = make_app(tmp_path / "new.db")
        add_study(app.state.db, "private", fast_condition())  # a write: the WAL exists
        files = side_files(tmp_path / "new.db")
        assert all(f.exists() for f in files)
        assert {f.name: mode(f) for f in files} == {f.name: 0o600 for f in files}
        app.state.db.close()
    finally:
        os.umask(old)


def test_an_existing_world_readable_database_is_made_private_when_opened(tmp_path):
    path = tmp_path / "old.db"
    app = make_app(path)
    app.state.db.close()
    keep = sqlite3.connect(path)  # holds the WAL and SHM open, as another process might
    keep.execute("PRAGMA journal_mode=WAL")
    keep.execute("CREATE TABLE IF NOT EXISTS scratch (x)")
    keep.execute("INSERT INTO scratch VALUES (1)")
    keep.commit()
    for f in side_files(path):
        os.chmod(f, 0o644)
    try:
        reopened = create_app(Settings(**database_settings(path), seed_demo=False, workers=1))
        assert {f.name: mode(f) for f in side_files(path)} == {
            f.name: 0o600 for f in side_files(path)
        }
        reopened.state.db.close()
    finally:
        keep.close()


def joined_with_markers(session) -> str:
    """A participant with distinctive text in their answers, pid and code; their token."""
    participant, _ = create_participant(session, get_study(session, "forgotten"), "en", PID)
    session.execute(update(Participant).where(Participant.id == participant.id).values(code=CODE))
    session.add(
        QuestionnaireResponse(
            participant_id=participant.id,
            page=1,
            name="demographics",
            answers={"education_other": ANSWER},
        )
    )
    return participant.id


def stored_token(session, participant_id: int) -> str:
    return session.scalar(
        select(text("token")).select_from(Participant).where(Participant.id == participant_id)
    )


def test_a_withdrawn_participant_is_in_no_byte_of_the_database_wal_or_shm(tmp_path):
    path = tmp_path / "coachable.db"
    app = make_app(path)
    db = app.state.db
    add_study(db, "forgotten", fast_condition())
    pid = db.call(joined_with_markers)
    token = db.call(stored_token, pid)
    markers = [CODE, ANSWER, PID, token]
    before = b"".join(f.read_bytes() for f in side_files(path) if f.exists())
    assert all(m.encode() in before for m in markers), "the markers were stored"

    client = TestClient(app)
    assert log_in(client).status_code == 303
    page = client.get(f"/admin/participants/{pid}")
    done = client.post(
        f"/admin/participants/{pid}/withdraw",
        data={"code": CODE.lower(), "csrf_token": form_csrf(page.text)},
        follow_redirects=False,
    )
    assert done.status_code == 303
    try:
        for f in side_files(path):
            content = f.read_bytes() if f.exists() else b""
            for marker in markers:
                assert marker.encode() not in content, f"{marker} is still in {f.name}"
    finally:
        db.close()


def stored_tokens(db) -> list[str]:
    return db.call(lambda s: list(s.scalars(select(text("token")).select_from(Participant))))


def test_the_database_holds_only_the_hash_of_a_participant_token(tmp_path):
    app = make_app(tmp_path / "hashed.db")
    add_study(app.state.db, "hashed", fast_condition())
    client = TestClient(app)
    token = client.post("/api/studies/hashed/participants", json={"language": "en"}).json()["token"]
    stored = stored_tokens(app.state.db)
    assert stored == [hashlib.sha256(token.encode()).hexdigest()]
    assert token.encode() not in (tmp_path / "hashed.db-wal").read_bytes()
    me = client.get("/api/participant", headers={"Authorization": f"Bearer {token}"})
    assert me.status_code == 200
    # A copy of the database opens no session: the stored value is no token.
    copied = client.get("/api/participant", headers={"Authorization": f"Bearer {stored[0]}"})
    assert copied.status_code == 401
    app.state.db.close()


def test_the_migration_hashes_the_tokens_stored_before(tmp_path):
    path = tmp_path / "older.db"
    app = make_app(path)
    add_study(app.state.db, "older", fast_condition())
    app.state.db.call(lambda s: create_participant(s, get_study(s, "older"), "en"))
    old_token = "x" * 43  # what 0006 stored: the token itself
    app.state.db.close()
    url = f"sqlite:///{path}"
    command.downgrade(alembic_config(url), "0006")
    with sqlite3.connect(path) as con:
        con.execute("UPDATE participant SET token = ?", (old_token,))
    upgrade(url)
    upgraded = create_app(Settings(**database_settings(path), seed_demo=False, workers=1))
    assert stored_tokens(upgraded.state.db) == [hashlib.sha256(old_token.encode()).hexdigest()]
    client = TestClient(upgraded)
    me = client.get("/api/participant", headers={"Authorization": f"Bearer {old_token}"})
    assert me.status_code == 200, "a participant who joined before the upgrade keeps their place"
    upgraded.state.db.close()
