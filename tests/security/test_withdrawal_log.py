"""Under ``coachable serve`` the withdrawal is logged, and the withdrawn code is in no log."""

from __future__ import annotations

import os
import re
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.admin.conftest import form_csrf

pytestmark = pytest.mark.sqlite_only

ROOT = Path(__file__).resolve().parents[2]
NAME = "withdrawer"
PASSWORD = "seven quiet otters under 41 bridges"
STUDY = "mountain-car-2"  # the demo study, seeded into the empty database


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def coachable(*args: str, cwd: Path, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COACHABLE_WORKERS": "1"}
    return subprocess.Popen([sys.executable, "-m", "coachable", *args], cwd=cwd, env=env, **kwargs)


def wait_until_up(url: str, server: subprocess.Popen) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert server.poll() is None, "the server stopped"
        try:
            if httpx.get(f"{url}/api/health", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise AssertionError("coachable serve did not start")


def logged_in(client: httpx.Client) -> str:
    """Log the client in; the session's CSRF token."""
    login = form_csrf(client.get("/admin/login").text)
    r = client.post(
        "/admin/login", data={"username": NAME, "password": PASSWORD, "csrf_token": login}
    )
    assert r.status_code == 303, r.text
    return form_csrf(client.get("/admin").text)


def test_a_withdrawal_under_coachable_serve_logs_the_line_and_never_the_code(tmp_path):
    db = tmp_path / "coachable.db"
    coachable("db", "upgrade", "--db", str(db), cwd=tmp_path).wait(120)
    made = coachable(
        *("admin", "create", NAME, "--db", str(db), "--password-stdin"),
        cwd=tmp_path,
        stdin=subprocess.PIPE,
        text=True,
    )
    made.communicate(f"{PASSWORD}\n", timeout=120)
    assert made.returncode == 0
    port = free_port()
    output = tmp_path / "serve.log"
    with output.open("w") as out:
        server = coachable(
            "serve", "--port", str(port), "--db", str(db), cwd=tmp_path, stdout=out, stderr=out
        )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_up(url, server)
        with httpx.Client(base_url=url, timeout=60) as client:
            joined = client.post(f"/api/studies/{STUDY}/participants", json={"language": "en"})
            code = joined.json()["code"]
            with sqlite3.connect(db) as con:
                (pid,) = con.execute(
                    "SELECT id FROM participant WHERE code = ?", (code,)
                ).fetchone()
            csrf = {"X-CSRF-Token": logged_in(client)}
            # The code in the URL is refused, with a message that says where it goes ...
            in_url = client.delete(
                f"/api/admin/participants/{pid}", params={"code": code}, headers=csrf
            )
            assert in_url.status_code == 400
            assert "request body" in in_url.json()["detail"]
            # ... and in the body it withdraws the participant.
            done = client.request(
                "DELETE", f"/api/admin/participants/{pid}", json={"code": code}, headers=csrf
            )
            assert done.status_code == 200, done.text
            assert done.json()["deleted"]["questionnaire answers"] == 0
    finally:
        server.terminate()
        server.wait(60)
    log = output.read_text()
    assert f"/api/admin/participants/{pid}" in log, "the access log was written"
    assert re.search(
        rf"server\.admin\.withdrawal_routes: participant #{pid} of study {STUDY} "
        rf"withdrawn by {NAME}",
        log,
    ), log[-3000:]
    assert code not in log
