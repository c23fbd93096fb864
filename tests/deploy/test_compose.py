"""docker-compose.yml and the Dockerfile: valid, and what they promise (no engine runs here)."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = shutil.which("docker-compose")


def compose(*args: str, password: str | None = None) -> subprocess.CompletedProcess:
    """Run docker-compose on the repository's file."""
    if COMPOSE is None:
        pytest.fail("docker-compose is not on PATH (make test installs Debian's docker-compose)")
    env = {k: v for k, v in os.environ.items() if k != "POSTGRES_PASSWORD"}
    if password is not None:
        env["POSTGRES_PASSWORD"] = password
    return subprocess.run(
        [COMPOSE, "-f", str(ROOT / "docker-compose.yml"), *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=60,
    )


def test_compose_file_is_valid():
    result = compose("config", "-q")
    assert result.returncode == 0, result.stderr


def test_postgres_profile_wires_the_app_to_the_database():
    result = compose("--profile", "postgres", "config", password="s3cret")
    assert result.returncode == 0, result.stderr
    config = result.stdout
    for service in ("app:", "db:", "app-postgres:"):
        assert f"  {service}" in config
    assert "postgresql+psycopg://coachable:s3cret@db/coachable" in config
    assert "coachable db upgrade && coachable serve" in config
    assert "coachable-data:" in config and "postgres-data:" in config


def test_services_listen_on_loopback_only_and_keep_data_in_volumes():
    text = (ROOT / "docker-compose.yml").read_text()
    assert '"127.0.0.1:8000:8000"' in text and "0.0.0.0:8000:8000" not in text
    assert "coachable-data:/data" in text
    assert "POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-}" in text  # no password in the repo


def test_dockerfile_installs_pinned_torch_first_and_runs_unprivileged():
    lines = (ROOT / "Dockerfile").read_text().splitlines()
    torch = next(i for i, line in enumerate(lines) if "torch==2.13.0" in line)
    project = next(i for i, line in enumerate(lines) if "pip install" in line and "-e" in line)
    assert torch < project
    assert any(line.startswith("USER coachable") for line in lines)
    for folder in ("agents", "envs", "server", "web", "migrations", "coachable"):
        assert any(line.startswith(f"COPY {folder} ") for line in lines), folder
