"""deploy/nginx.conf in front of two `coachable serve` processes that share one database.

The shipped file runs as it is, with only its addresses, certificate and log path changed:
nginx on loopback with a certificate made for the test, two server processes on the database
of ``tests.database`` (PostgreSQL on a PostgreSQL run, else one SQLite file). nginx's access
log names the process (``upstream=``) that served each request and each WebSocket.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import os
import re
import shutil
import socket
import ssl
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
from websockets.asyncio.client import connect

from server.db.engine import Database
from server.live import sim_client
from server.live.sim_client import SimulatedPage
from server.studies.service import create_study
from server.studies.spec import EvaluationSpec, StudySpec
from tests.database import database_url
from tests.server.conftest import fast_condition, join_training
from tests.server.test_live import run_rows

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "deploy" / "nginx.conf"
SLUG = "proxied"
LOG_LINE = re.compile(
    r'"(?P<method>\S+) (?P<path>\S+) [^"]*" (?P<status>\d+) \d+ '
    r"route=(?P<route>\S+) upstream=(?P<upstream>\S+)"
)


def free_port() -> int:
    """A loopback port no one listens on right now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_until(ready, what: str, timeout: float = 120.0, alive=None) -> None:
    """Poll ``ready()`` until it is true; fail naming ``what`` (``alive()`` false: at once)."""
    deadline = time.monotonic() + timeout
    while not ready():
        if (alive is not None and not alive()) or time.monotonic() > deadline:
            pytest.fail(f"{what} did not come up")
        time.sleep(0.1)


def listening(port: int) -> bool:
    """Something accepts connections on loopback ``port``."""
    with socket.socket() as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


def nginx_binary() -> str:
    """Debian's nginx, installed with apt-get when it is missing; the test fails if it cannot be
    (make test installs it with the browser tools), since a skipped proxy test tests nothing."""
    found = shutil.which("nginx") or shutil.which("nginx", path="/usr/sbin:/sbin")
    if found:
        return found
    sudo = [] if os.geteuid() == 0 else ["sudo", "-n"]
    if sudo and shutil.which("sudo") is None:
        pytest.fail("nginx is not installed, and without root or sudo apt-get cannot install it")
    apt = [*sudo, "env", "DEBIAN_FRONTEND=noninteractive", "apt-get"]
    for command in ([*apt, "update", "-qq"], [*apt, "install", "-y", "-qq", "nginx"]):
        result = subprocess.run(command, capture_output=True, text=True, timeout=900)
        if result.returncode != 0:
            pytest.fail(f"nginx is not installed and apt-get could not install it: {result.stderr}")
    found = shutil.which("nginx", path="/usr/sbin:/sbin:/usr/bin")
    if not found:
        pytest.fail("apt-get installed nginx, but no nginx binary was found")
    return found


def self_signed_certificate(folder: Path) -> tuple[Path, Path]:
    """A certificate for 127.0.0.1 and its key, made with openssl."""
    cert, key = folder / "cert.pem", folder / "key.pem"
    subprocess.run(
        ["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1"]
        + ["-nodes", "-days", "2", "-subj", "/CN=127.0.0.1"]
        + ["-addext", "subjectAltName=IP:127.0.0.1", "-keyout", str(key), "-out", str(cert)],
        check=True,
        capture_output=True,
        timeout=60,
    )
    return cert, key


def site_config(text: str, replacements: dict[str, str]) -> str:
    """The shipped file with its example addresses and paths replaced (each must be there)."""
    for old, new in replacements.items():
        assert old in text, f"deploy/nginx.conf no longer has {old!r}"
        text = text.replace(old, new)
    return text


def write_nginx_config(
    folder: Path, ports: list[int], https_port: int, http_port: int
) -> tuple[Path, Path]:
    """nginx.conf in ``folder``: the shipped site before ``ports``; the certificate and the
    access log's path."""
    cert, key = self_signed_certificate(folder)
    access_log = folder / "access.log"
    site = site_config(
        SHIPPED.read_text(),
        {
            "server 127.0.0.1:8001": f"server 127.0.0.1:{ports[0]}",
            "server 127.0.0.1:8002": f"server 127.0.0.1:{ports[1]}",
            "listen 80;": f"listen 127.0.0.1:{http_port};",
            "listen 443 ssl;": f"listen 127.0.0.1:{https_port} ssl;",
            "/etc/letsencrypt/live/study.example.org/fullchain.pem": str(cert),
            "/etc/letsencrypt/live/study.example.org/privkey.pem": str(key),
            "/var/log/nginx/coachable.log": str(access_log),
        },
    )
    (folder / "coachable.conf").write_text(site)
    temp = "\n".join(
        f"    {kind}_temp_path {folder / kind};"
        for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi")
    )
    # As root, nginx's workers would drop to nobody, who cannot enter the test's folders.
    user = "user root;\n" if os.geteuid() == 0 else ""
    (folder / "nginx.conf").write_text(
        f"{user}worker_processes 1;\npid {folder / 'nginx.pid'};\n"
        f"error_log {folder / 'error.log'} warn;\nevents {{ worker_connections 256; }}\n"
        f"http {{\n{temp}\n    access_log off;\n    include {folder / 'coachable.conf'};\n}}\n"
    )
    return cert, access_log


@dataclass
class Proxy:
    """nginx on loopback before two server processes, and the database they share."""

    https_port: int
    http_port: int
    upstreams: list[str]
    access_log: Path
    db: Database
    tls: ssl.SSLContext
    servers: list[subprocess.Popen]
    """The two ``coachable serve`` processes, in the order of ``upstreams``."""
    folder: Path

    @property
    def url(self) -> str:
        return f"https://127.0.0.1:{self.https_port}"

    @property
    def ws_url(self) -> str:
        return f"wss://127.0.0.1:{self.https_port}/ws/live"

    def browser(self) -> httpx.Client:
        """A client that, like a browser, keeps the cookies it is given."""
        return httpx.Client(base_url=self.url, verify=self.tls, timeout=30)

    def served(self, route: str, path: str, times: int) -> list[dict[str, str]]:
        """The access log's lines of one routing cookie, once ``path`` is in ``times`` of them
        (nginx logs a request when it ends, a WebSocket when it closes)."""

        def lines() -> list[dict[str, str]]:
            text = self.access_log.read_text() if self.access_log.exists() else ""
            found = (LOG_LINE.search(line) for line in text.splitlines())
            return [m.groupdict() for m in found if m and m["route"] == route]

        wait_until(lambda: sum(x["path"] == path for x in lines()) >= times, "the log", 30)
        return lines()


@contextlib.contextmanager
def running_proxy(
    folder: Path, study: StudySpec, settings: dict[str, str] | None = None
) -> Iterator[Proxy]:
    """nginx with the shipped file before two ``coachable serve`` processes on one database
    that holds ``study``; ``settings``: more environment variables for both processes."""
    nginx = nginx_binary()
    url = database_url(folder / "shared.db")
    db = Database(url)
    db.call(create_study, study)

    ports, https_port, http_port = [free_port(), free_port()], free_port(), free_port()
    cert, access_log = write_nginx_config(folder, ports, https_port, http_port)
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "COACHABLE_SEED_DEMO": "false",
        "COACHABLE_BEHIND_TLS": "true",
        "COACHABLE_PUBLIC_URL": f"https://127.0.0.1:{https_port}",
        "COACHABLE_GRACE_PERIOD": "30",
        **(settings or {}),
    }
    processes: list[subprocess.Popen] = []
    try:
        for port in ports:
            command = [sys.executable, "-m", "coachable", "serve", "--port", str(port)]
            log = folder / f"server-{port}.log"
            server = subprocess.Popen(
                [*command, "--db", url, "--workers", "1"],
                cwd=folder,
                env=env,
                stdout=log.open("w"),
                stderr=subprocess.STDOUT,
            )
            processes.append(server)
        nginx_command = [nginx, "-p", str(folder), "-c", str(folder / "nginx.conf")]
        nginx_process = subprocess.Popen(
            [*nginx_command, "-e", "stderr", "-g", "daemon off;"],
            stdout=subprocess.DEVNULL,
            stderr=(folder / "nginx.out").open("w"),
        )
        processes.append(nginx_process)
        for port, server in zip(ports, processes, strict=False):
            wait_until(
                lambda port=port: listening(port),
                f"coachable serve on port {port} (see {folder / f'server-{port}.log'})",
                alive=lambda server=server: server.poll() is None,
            )
        wait_until(
            lambda: listening(https_port),
            f"nginx (see {folder / 'nginx.out'})",
            30,
            alive=lambda: nginx_process.poll() is None,
        )
        tls = ssl.create_default_context(cafile=str(cert))
        upstreams = [f"127.0.0.1:{port}" for port in ports]
        yield Proxy(https_port, http_port, upstreams, access_log, db, tls, processes[:2], folder)
    finally:
        for process in processes:
            if process.poll() is None:
                process.terminate()
        for process in processes:
            try:
                process.wait(60)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(10)
        db.close()


@pytest.fixture(scope="module")
def proxy(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proxy]:
    # No evaluation after the run: its process would only take the machine's cores.
    study = StudySpec(
        slug=SLUG,
        name=SLUG,
        condition_order="fixed",
        conditions=[fast_condition(episodes_per_run=1, runs=1)],
        evaluation=EvaluationSpec(episodes=0),
    )
    with running_proxy(tmp_path_factory.mktemp("proxy"), study) as running:
        yield running


def test_every_request_and_the_websocket_of_a_participant_reach_one_process(proxy, monkeypatch):
    with proxy.browser() as browser:
        first = browser.get(f"/s/{SLUG}")  # the study link, before any cookie
        assert first.status_code == 200
        route = browser.cookies["coachable_route"]
        assert re.fullmatch(r"[0-9a-f]{32}", route)
        token = join_training(proxy.url, SLUG, client=browser)
        again = browser.get("/static/study.css")
        assert again.status_code == 200 and "coachable_route" not in again.headers.get(
            "set-cookie", ""
        )

    # A browser sends its cookies with the WebSocket handshake; the simulated page is handed
    # them, and the test's certificate, through its connect.
    monkeypatch.setattr(
        sim_client,
        "connect",
        functools.partial(
            connect, ssl=proxy.tls, additional_headers={"Cookie": f"coachable_route={route}"}
        ),
    )

    async def reload_mid_episode():
        first = SimulatedPage(proxy.ws_url, token)
        await first.open()
        await first.wait_paint(lambda p: p.step >= 20, 60)
        await first.close()  # the participant reloads the page
        second = SimulatedPage(proxy.ws_url, token)
        await second.open()
        welcome = await second.wait_type("welcome")
        end = await second.wait_type("training_end", timeout=90)
        await second.close()
        return welcome, end

    welcome, _ = asyncio.run(reload_mid_episode())
    # The page came back to the session it left, in the same process's memory.
    assert welcome["resumed"] is True
    runs, episodes, _, _ = run_rows(proxy.db, token)
    (episode,) = episodes[runs[0].id]
    assert runs[0].status == "completed" and episode.pauses == 1
    assert episode.outcome in ("terminated", "truncated")

    served = proxy.served(route, "/ws/live", 2)
    paths = [line["path"] for line in served]
    assert paths.count("/ws/live") == 2
    assert f"/s/{SLUG}" in paths and "/api/participant/pages/2" in paths
    assert {line["status"] for line in served if line["path"] == "/ws/live"} == {"101"}
    assert len({line["upstream"] for line in served}) == 1, served


def test_participants_spread_over_both_processes(proxy):
    chosen = {}
    for _ in range(24):  # all on one process by chance: 2 in 2**24
        with proxy.browser() as browser:
            assert browser.get("/api/health").json()["status"] == "ok"
            route = browser.cookies["coachable_route"]
            assert browser.get("/api/health").status_code == 200
        (upstream,) = {line["upstream"] for line in proxy.served(route, "/api/health", 2)}
        chosen[route] = upstream
    assert len(chosen) == 24
    assert set(chosen.values()) == set(proxy.upstreams)


def test_plain_http_is_sent_to_https(proxy):
    r = httpx.get(f"http://127.0.0.1:{proxy.http_port}/s/{SLUG}?pid=7", follow_redirects=False)
    assert r.status_code == 301
    assert r.headers["location"] == f"https://127.0.0.1/s/{SLUG}?pid=7"
