"""The ``coachable`` command line: help on every subcommand, envs, demo; a database that is not
there, failures said in one line, start-up without the heavy modules."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

from coachable.cli import COMMANDS, build_parser, main


@pytest.mark.parametrize("name", [c[0] for c in COMMANDS])
def test_every_subcommand_has_help(name, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([name, "--help"])
    assert exit_info.value.code == 0
    assert "usage: coachable " + name in capsys.readouterr().out


def test_envs_lists_metadata(capsys):
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    assert "mountain_car  (coachable/MountainCar-v0)" in out
    assert "68 ms" in out and "1200 ms (variants: 800 ms)" in out
    assert main(["envs", "--json", "--lang", "de"]) == 0
    data = json.loads(capsys.readouterr().out)
    taxi = next(e for e in data if e["name"] == "taxi")
    assert taxi["interaction_limit"] == 20 and taxi["veto"] is True
    assert [a["label"]["de"] for a in taxi["actions"]] == ["Hoch", "Rechts", "Runter", "Links"]


def test_demo_writes_an_animation_of_the_last_episode(tmp_path, capsys):
    assert (
        main(
            [
                "demo",
                "gridworld",
                "--algorithm",
                "advice",
                "--episodes",
                "2",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert out.count("episode ") == 3
    path = tmp_path / "gridworld-advice.gif"
    with Image.open(path) as gif:
        assert gif.n_frames >= 2
        assert gif.size == (12 * 48, 11 * 48)


def test_demo_rejects_an_unknown_env(capsys):
    with pytest.raises(SystemExit):
        main(["demo", "pong"])
    assert "invalid choice: 'pong'" in capsys.readouterr().err


# -- What a newcomer meets: databases that are not there, failures as one line -----------------

ROOT = Path(__file__).resolve().parents[1]


def coachable(*args: str, cwd: Path, stdin: int | None = subprocess.DEVNULL, env=None):
    """``coachable ARGS`` in a real process; its completed process (text output)."""
    return subprocess.run(
        [sys.executable, "-m", "coachable", *args],
        cwd=cwd,
        stdin=stdin,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})},
    )


def upgraded(path: Path) -> Path:
    """``path`` as a migrated SQLite file (``coachable db upgrade``)."""
    assert main(["db", "upgrade", "--db", str(path)]) == 0
    return path


@pytest.mark.parametrize(
    "command",
    [
        ["export", "mountain-car-2", "--out", "{tmp}/data"],
        ["withdraw", "mountain-car-2", "K7QD2M9X"],
        ["evaluate", "--study", "mountain-car-2"],
        ["admin", "create", "alice", "--password-stdin"],
        ["db", "current"],
    ],
)
def test_a_database_file_that_is_not_there_is_refused(tmp_path, capsys, command):
    mistyped = tmp_path / "coachabel.db"
    args = [a.format(tmp=tmp_path) for a in command]
    assert main([*args, "--db", str(mistyped)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"coachable {command[0]}: error: no database at {mistyped}; "
        f"`coachable db upgrade --db {mistyped}` creates one\n"
    )
    assert not mistyped.exists() and not (tmp_path / "data").exists()


def test_db_upgrade_creates_the_file_serve_may_too(tmp_path, capsys):
    from coachable.database_option import check_database

    path = tmp_path / "new.db"
    check_database(build_parser(["serve"]).parse_args(["serve", "--db", str(path)]))
    assert main(["db", "upgrade", "--db", str(path)]) == 0
    assert path.exists() and "at revision" in capsys.readouterr().out
    assert main(["db", "current", "--db", str(path)]) == 0


@pytest.mark.parametrize("command", [["db", "upgrade"], ["export", "s", "--out", "out"]])
def test_a_database_in_a_folder_that_is_not_there_is_one_line(tmp_path, command):
    path = tmp_path / "no" / "such" / "folder" / "coachable.db"
    done = coachable(*command, "--db", str(path), cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr == (
        f"coachable {command[0]}: error: no folder {path.parent} for the database {path}; "
        f"create it first (mkdir -p {path.parent})\n"
    )
    assert not (tmp_path / "no").exists()


def test_export_into_an_existing_file_is_one_line(tmp_path, capsys):
    db = upgraded(tmp_path / "coachable.db")
    capsys.readouterr()
    target = tmp_path / "data"
    target.write_text("not a folder")
    assert main(["export", "mountain-car-2", "--out", str(target), "--db", str(db)]) == 2
    assert capsys.readouterr().err == (
        f"coachable export: error: --out: {target} is a file; name the folder to write into\n"
    )
    assert target.read_text() == "not a folder"


def closed_port() -> int:
    """A port on 127.0.0.1 that nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_db_upgrade_of_an_unreachable_postgresql_names_it_without_the_password(tmp_path):
    port = closed_port()
    url = f"postgresql://coachable:s3cr3t-pw@127.0.0.1:{port}/coachable"
    done = coachable("db", "upgrade", "--db", url, cwd=tmp_path)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and "s3cr3t-pw" not in done.stderr
    assert done.stderr.startswith(
        f"coachable db: error: cannot use postgresql://coachable:***@127.0.0.1:{port}/coachable: "
    )
    assert "Connection refused" in done.stderr and done.stderr.count("\n") == 1


def test_a_missing_postgresql_driver_says_which_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "psycopg", None)  # import psycopg fails as if not installed
    url = f"postgresql://coachable:pw@127.0.0.1:{closed_port()}/coachable"
    assert main(["db", "upgrade", "--db", url]) == 2
    err = capsys.readouterr().err
    assert "needs the psycopg driver" in err and "pw@" not in err
    assert (
        "install the postgres extra from the checkout: .venv/bin/pip install -e '.[postgres]'"
        in err
    )


def test_admin_create_without_a_terminal_says_how_to_pass_the_password(tmp_path):
    db = upgraded(tmp_path / "coachable.db")
    done = coachable("admin", "create", "alice", "--db", str(db), cwd=tmp_path)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1
    assert "standard input is not a terminal" in done.stderr and "--password-stdin" in done.stderr
    piped = subprocess.run(
        [
            sys.executable,
            "-m",
            "coachable",
            "admin",
            "create",
            "alice",
            "--password-stdin",
            "--db",
            str(db),
        ],
        cwd=tmp_path,
        input="a long enough password\n",
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout == "created dashboard account 'alice'\n"


# -- Start-up time and output -------------------------------------------------------------------


def test_the_command_line_imports_no_heavy_module_before_a_command_needs_it(tmp_path):
    script = (
        "import sys\n"
        "import coachable.cli\n"
        "try:\n"
        "    coachable.cli.main(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(' '.join(m for m in ('torch', 'scipy', 'matplotlib', 'sqlalchemy', 'gymnasium')"
        " if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert "usage: coachable" in done.stdout
    assert done.stdout.splitlines()[-1] == ""


def test_counts_are_singular_for_one():
    from coachable.plurals import counted
    from coachable.withdraw_command import listing

    assert [counted(n, "studies") for n in (0, 1, 2)] == ["0 studies", "1 study", "2 studies"]
    assert counted(1, "participants") == "1 participant"
    assert listing({"steps": 1, "interactions": 0, "runs": 2}) == "1 step, 0 interactions, 2 runs"


def test_export_without_minari_says_how_to_install_it_from_the_checkout(
    tmp_path, capsys, monkeypatch
):
    import importlib.util

    db = upgraded(tmp_path / "coachable.db")
    capsys.readouterr()
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "minari" else real(name, *a)
    )
    out = tmp_path / "data"
    assert main(["export", "s", "--out", str(out), "--minari", "--db", str(db)]) == 2
    assert capsys.readouterr().err == (
        "coachable export: error: minari: the Minari export needs minari; "
        "install it with .venv/bin/pip install -e '.[minari]'\n"
    )
