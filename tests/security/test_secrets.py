"""No secret is committed: no private key, no cloud key, no password outside the test fixtures."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from server.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
# The patterns are written so that this file's own source does not match them.
KEYS = {
    "private key": re.compile("-----BEGIN " + "(?:[A-Z0-9]+ )*PRIVATE KEY( BLOCK)?-----"),
    "AWS access key id": re.compile(r"\b(?:AKIA|ASIA)[0-9A-Z]{16}\b"),
    "AWS secret key": re.compile(r"(?i)aws_secret_access_key\s*[:=]\s*['\"]?[A-Za-z0-9/+]{40}"),
    "GitHub token": re.compile(r"\bgh[pousr]_[A-Za-z0-9]{36,}\b"),
    "Slack token": re.compile(r"\bxox[abprs]-[A-Za-z0-9-]{10,}"),
    "Google API key": re.compile(r"\bAIza[0-9A-Za-z_\-]{35}\b"),
}
"""Secrets that may not be anywhere in the repository, tests included."""
LITERALS = {
    "password literal": re.compile(
        r"(?i)\b[\w-]*(?:password|passwd|secret|api_?key|auth_?token|access_?token)[\w-]*"
        r"""['"]?\s*[:=]\s*['"]([^'"\s{}$<>]{6,})['"]"""
    ),
    "credentials in a URL": re.compile(r"\b[a-z][a-z0-9+.-]*://[^/\s:@'\"]+:([^@\s/$'\"{<]+)@"),
}
"""Secrets that only the tests' fixtures may spell out."""
PLACEHOLDER = re.compile(r"[A-Z][A-Z0-9_]*|\.\.\.|x+|\*+")
"""What documentation writes where the reader puts their own secret: ``PASSWORD``, ``...``."""
SECRET_FILES = re.compile(r"(^|/)(\.env|id_rsa|id_ed25519|[^/]*\.(pem|key|p12|pfx))$")


def repository_files() -> list[str]:
    """The tracked files, and the new ones git does not ignore."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    )
    return sorted({name for name in listed.stdout.decode().split("\0") if name})


def text_of(name: str) -> str | None:
    """The file's text; None for a binary, a large data file or a file deleted meanwhile."""
    path = ROOT / name
    try:
        data = path.read_bytes()[:2_000_000]
    except (FileNotFoundError, IsADirectoryError):
        return None
    if b"\0" in data[:8192]:
        return None
    return data.decode("utf-8", errors="replace")


def findings(name: str, text: str) -> list[str]:
    """What in ``text`` looks like a committed secret."""
    patterns = dict(KEYS)
    if not name.startswith("tests/"):
        patterns |= LITERALS
    return [
        f"{name}: {kind} {match.group(0)[:40]!r}"
        for kind, pattern in patterns.items()
        for match in pattern.finditer(text)
        if not (kind in LITERALS and PLACEHOLDER.fullmatch(match.group(1)))
    ]


@pytest.fixture(scope="module")
def files() -> list[str]:
    """The repository's files."""
    try:
        found = repository_files()
    except (OSError, subprocess.CalledProcessError):
        pytest.fail("the secrets scan needs git and the repository's .git")
    assert "server/security.py" in found and "pyproject.toml" in found
    return found


def test_no_secret_is_committed(files):
    found = []
    for name in files:
        text = text_of(name)
        if text is not None:
            found += findings(name, text)
    assert found == []


def test_no_key_or_environment_file_is_committed(files):
    assert [name for name in files if SECRET_FILES.search(name)] == []


@pytest.mark.parametrize(
    ("sample", "kind"),
    [
        ("-----BEGIN " + "RSA PRIVATE KEY-----\nMIIE", "private key"),
        ("-----BEGIN " + "PRIVATE KEY-----", "private key"),
        ("key = AKIA" + "Z" * 16, "AWS access key id"),
        ("aws_secret_access_key = " + "a" * 40, "AWS secret key"),
        ("token: ghp_" + "a1" * 18, "GitHub token"),
        ('password = "hunter22"', "password literal"),
        ("db_password: 'Tr0ub4dor&3'", "password literal"),
        ('SECRET_KEY = "0123456789abcdef"', "password literal"),
        ("DATABASE_URL=postgresql://coachable:letmein@db/coachable", "credentials in a URL"),
    ],
)
def test_the_scan_finds_each_kind_of_secret(sample, kind):
    assert [f for f in findings("server/x.py", sample) if f"x.py: {kind} " in f], sample


@pytest.mark.parametrize(
    "sample",
    [
        'password = "${POSTGRES_PASSWORD}"',
        "postgresql+psycopg://coachable:${POSTGRES_PASSWORD:-}@db/coachable",
        "postgresql://coachable:<password>@db.example.org/coachable",
        "DATABASE_URL=postgresql+psycopg://coachable:PASSWORD@127.0.0.1/coachable",
        'password = "..."',
        'data-token="{{ token }}"',
        "password: Annotated[str, Form()]",
        "password = getpass.getpass('password: ')",
    ],
)
def test_placeholders_are_not_secrets(sample):
    assert findings("server/x.py", sample) == []


def test_the_default_settings_hold_no_secret(monkeypatch):
    for name in ("DATABASE_URL", "COACHABLE_DATABASE_URL", "COACHABLE_PUBLIC_URL"):
        monkeypatch.delenv(name, raising=False)
    settings = Settings(_env_file=None)
    assert settings.database_url is None, "no database password is built in"
    for name, field in Settings.model_fields.items():
        if re.search(r"password|secret|token|key", name):
            assert field.default is None, name
        default = getattr(settings, name)
        if isinstance(default, str | Path):
            assert not LITERALS["credentials in a URL"].search(str(default)), name
