"""Dashboard accounts: no trivial password, no look-alike name (``coachable admin create``)."""

from __future__ import annotations

import io

import pytest
from fastapi.testclient import TestClient

from coachable.cli import main
from server.admin.accounts import check_password, create_admin
from server.admin.passwords import common_passwords, password_problem
from tests.admin.conftest import PASSWORD, USERNAME, log_in, make_app
from tests.database import database_arg


def admin_create(db, monkeypatch, capsys, username: str, password: str) -> tuple[int, str]:
    """``coachable admin create USERNAME --password-stdin``: its exit code and what it printed."""
    assert main(["db", "upgrade", "--db", database_arg(db)]) == 0  # admin create needs one
    capsys.readouterr()
    monkeypatch.setattr("sys.stdin", io.StringIO(password + "\n"))
    code = main(["admin", "create", username, "--password-stdin", "--db", database_arg(db)])
    out = capsys.readouterr()
    return code, out.out + out.err


@pytest.mark.parametrize(
    ("password", "message"),
    [
        ("aaaaaaaaaa", "password: is one character repeated"),
        (" " * 10, "password: is one character repeated"),
        ("1234567890", "password: is a run along the alphabet, the digits or a keyboard row"),
        ("qwertyuiop", "password: is a run along the alphabet, the digits or a keyboard row"),
        ("abcabcabcabc", "password: is a short pattern repeated"),
        ("password123", "password: is one of the most common passwords"),
        ("P@ssw0rd2024!", "password: is one of the most common passwords"),
        ("iloveyou1234", "password: is one of the most common passwords"),
        ("alice.lab.2024", "password: must not contain the account's name"),
        ("short", "password: needs at least 10 characters"),
    ],
)
def test_admin_create_refuses_a_trivial_password(tmp_path, monkeypatch, capsys, password, message):
    code, said = admin_create(tmp_path / "weak.db", monkeypatch, capsys, "alice", password)
    assert code == 2
    assert message in said


@pytest.mark.parametrize(
    ("username", "named"),
    [
        ("ali\u200bce", "U+200B ZERO WIDTH SPACE"),
        ("alice smith", "U+0020 SPACE"),
        ("alice\u0007", "U+0007"),
        ("\u0430lice", "U+0430 CYRILLIC SMALL LETTER A"),
    ],
)
def test_admin_create_refuses_a_name_outside_the_printable_set(
    tmp_path, monkeypatch, capsys, username, named
):
    code, said = admin_create(tmp_path / "names.db", monkeypatch, capsys, username, PASSWORD)
    assert code == 2
    assert "username: may contain only the letters A-Z and a-z, digits and . _ - @" in said
    assert named in said


def test_names_are_normalised_and_unique_ignoring_case(tmp_path, monkeypatch, capsys):
    db = tmp_path / "case.db"
    code, said = admin_create(db, monkeypatch, capsys, "  ａｌｉｃｅ ", PASSWORD)
    assert (code, said.strip()) == (0, "created dashboard account 'alice'")
    for twin in ("ALICE", "Alice", " alice"):
        code, said = admin_create(db, monkeypatch, capsys, twin, "another fine password")
        assert code == 2
        assert "username: an account called" in said and "exists already" in said


def test_a_name_logs_in_whatever_its_case(tmp_path):
    app = make_app(tmp_path / "login.db")
    try:
        client = TestClient(app)
        assert log_in(client, username=f" {USERNAME.upper()} ").status_code == 303
        assert app.state.db.call(check_password, USERNAME.title(), PASSWORD) is not None
    finally:
        app.state.db.close()


def test_create_admin_applies_the_same_rules_to_every_caller(tmp_path):
    app = make_app(tmp_path / "rules.db")
    try:
        with pytest.raises(ValueError, match="password: is one character repeated"):
            app.state.db.call(create_admin, "carol", "zzzzzzzzzzzz")
        with pytest.raises(ValueError, match="exists already"):
            app.state.db.call(create_admin, USERNAME.upper(), "a different passphrase")
    finally:
        app.state.db.close()


def test_the_bundled_list_holds_the_usual_suspects_and_passes_a_passphrase():
    listed = common_passwords()
    assert 1000 <= len(listed) <= 5000
    assert {"password", "qwerty123", "123456789", "iloveyou", "1q2w3e4r5t"} <= listed
    assert password_problem("correct horse battery", "alice") is None
    assert password_problem("Tr0ub4dor&3-meadow", "alice") is None
