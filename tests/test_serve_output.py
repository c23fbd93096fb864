"""What `coachable serve` tells a newcomer: the participant link, the dashboard, an account."""

from __future__ import annotations

import signal
import subprocess

from tests.security.test_withdrawal_log import coachable, free_port, wait_until_up


def test_serve_prints_the_participant_link_the_dashboard_and_how_to_make_an_account(tmp_path):
    port = free_port()
    db = tmp_path / "coachable.db"
    server = coachable(
        "serve",
        "--db",
        str(db),
        "--port",
        str(port),
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        wait_until_up(f"http://127.0.0.1:{port}", server)
    finally:
        server.send_signal(signal.SIGINT)
        out, _ = server.communicate(timeout=60)
    base = f"http://127.0.0.1:{port}"
    assert f"participant link {base}/s/mountain-car-2" in out
    assert f"dashboard: {base}/admin (an account: coachable admin create NAME --db {db})" in out
