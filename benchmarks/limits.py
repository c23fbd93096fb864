"""The review's attacks on a server that faces the network itself, scaled down to stay bounded.

Starts the server twice on loopback, once with uvicorn's defaults (httptools, no limits) and
once as ``coachable serve`` runs it (server/limits.py), and prints what each attack did:

    python benchmarks/limits.py

- headers: 10 connections each sending 1 MB of headers; the server's memory (RSS) after.
- body: a 20 MB form body to the study link's join; memory, status, participants created.
- slowloris: 20 connections sending a request head one byte every 0.5 s for 20 s; how many are
  still open at the end.
- idle: 1100 connections that send nothing, to a server started with a soft limit of 1024
  descriptors (a common default), then one participant joining: what the join gets while they
  are open, how many are still open 15 s later, and what a join gets then.

Everything goes to 127.0.0.1; the run takes about three minutes.
"""

from __future__ import annotations

import contextlib
import os
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUNNER = """
import sys, uvicorn
from server.app import create_app
from server.limits import connection_options, raise_descriptor_limit
from server.settings import Settings
limited = sys.argv[3] == "limited"
# uvicorn's defaults: no body limit either (what the review attacked)
body = {} if limited else {"max_body_bytes": 10**12, "body_timeout_s": 10**6}
settings = Settings(db_path=sys.argv[1], seed_demo=True, workers=1, **body)
app = create_app(settings)
extra = connection_options(settings, raise_descriptor_limit()) if limited else {}
uvicorn.run(app, host="127.0.0.1", port=int(sys.argv[2]), log_level="error", **extra)
"""
STUDY = "mountain-car-2"
IDLE = 1100
SERVER_DESCRIPTORS = 1024


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def request(port: int, raw: bytes, timeout: float = 30) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        with contextlib.suppress(OSError):
            sock.sendall(raw)
        chunks = []
        try:
            while data := sock.recv(65536):
                chunks.append(data)
        except OSError:
            pass
        return b"".join(chunks)


def status(reply: bytes) -> str:
    return reply.split(b" ", 2)[1].decode() if reply.startswith(b"HTTP/") else "closed"


def join(port: int) -> str:
    body = b'{"language": "en"}'
    raw = (
        f"POST /api/studies/{STUDY}/participants HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
        f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
    ).encode() + body
    return status(request(port, raw, timeout=10))


def headers_attack(port: int) -> None:
    socks = []
    for _ in range(10):
        sock = socket.create_connection(("127.0.0.1", port), timeout=30)
        try:
            sock.sendall(b"GET /api/health HTTP/1.1\r\nHost: x\r\n")
            for _ in range(1024):
                sock.sendall(b"X-Pad: " + b"a" * 1015 + b"\r\n")
        except OSError:
            pass
        socks.append(sock)
    time.sleep(1)
    for sock in socks:
        sock.close()


def body_attack(port: int) -> str:
    size = 20 * 1024 * 1024
    head = (
        f"POST /s/{STUDY}/join HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
        f"Content-Type: application/x-www-form-urlencoded\r\nContent-Length: {size}\r\n\r\n"
    ).encode()
    with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
        sock.sendall(head + b"language=en&pid=")
        sent = 0
        try:
            while sent < size - 16:
                sock.sendall(b"p" * 65536)
                sent += 65536
        except OSError:
            pass
        try:
            return status(sock.recv(65536))
        except OSError:
            return "closed"


def still_open(socks: list[socket.socket]) -> int:
    count = 0
    for sock in socks:
        sock.setblocking(False)
        try:
            data = sock.recv(65536)
            if not data:
                continue
            count += not data.startswith(b"HTTP/1.1 408")
        except BlockingIOError:
            count += 1
        except OSError:
            continue
    return count


def slowloris(port: int) -> int:
    socks = [socket.create_connection(("127.0.0.1", port), timeout=5) for _ in range(20)]
    head = b"GET /api/health HTTP/1.1\r\nHost: x\r\nX-Slow: " + b"a" * 100
    start = time.monotonic()
    i = 0
    while time.monotonic() - start < 20:
        for sock in socks:
            with contextlib.suppress(OSError):
                sock.send(head[i % len(head) : i % len(head) + 1])
        i += 1
        time.sleep(0.5)
    count = still_open(socks)
    for sock in socks:
        sock.close()
    return count


def idle(port: int) -> tuple[str, int, str]:
    socks = []
    for _ in range(IDLE):
        try:
            socks.append(socket.create_connection(("127.0.0.1", port), timeout=5))
        except OSError:
            break
    time.sleep(0.5)
    during = join_or_timeout(port)
    time.sleep(15)
    count = still_open(socks)
    after = join_or_timeout(port)
    for sock in socks:
        sock.close()
    return during, count, after


def join_or_timeout(port: int) -> str:
    try:
        return join(port)
    except OSError:
        return "timed out"


def run(mode: str) -> dict[str, str]:
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        env = {**os.environ, "PYTHONPATH": str(ROOT), "COACHABLE_SEED_DEMO": "true"}
        server = subprocess.Popen(
            [sys.executable, "-c", RUNNER, str(Path(tmp) / "c.db"), str(port), mode],
            env=env,
            cwd=tmp,
            preexec_fn=low_descriptor_limit,
        )
        try:
            deadline = time.monotonic() + 120
            while not (_up(port) and join(port) == "201"):
                if time.monotonic() > deadline:
                    raise RuntimeError("the server did not start")
                time.sleep(0.5)
            base = rss_mb(server.pid)
            headers_attack(port)
            after_headers = rss_mb(server.pid)
            body = body_attack(port)
            time.sleep(1)
            after_body = rss_mb(server.pid)
            slow = slowloris(port)
            during, left, after = idle(port)
            return {
                "RSS at start": f"{base:.0f} MB",
                "10 x 1 MB headers": f"+{after_headers - base:.0f} MB",
                "20 MB form body": f"{body}, +{after_body - after_headers:.0f} MB",
                "slowloris open after 20 s": f"{slow} of 20",
                f"join during {IDLE} idle": during,
                "idle open after 15 s": f"{left} of {IDLE}",
                "join after 15 s": after,
            }
        finally:
            server.terminate()
            server.wait(60)


def low_descriptor_limit() -> None:
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    resource.setrlimit(resource.RLIMIT_NOFILE, (SERVER_DESCRIPTORS, hard))


def _up(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
        return True
    except OSError:
        return False


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def main() -> None:
    results = {mode: run(mode) for mode in ("defaults", "limited")}
    rows = list(results["defaults"])
    width = max(len(r) for r in rows)
    print(f"{'':{width}}  {'uvicorn defaults':>22}  {'coachable serve':>22}")
    for row in rows:
        print(f"{row:{width}}  {results['defaults'][row]:>22}  {results['limited'][row]:>22}")


if __name__ == "__main__":
    main()
