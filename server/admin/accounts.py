"""Dashboard accounts and login sessions: argon2 password hashes, hashed session cookies."""

from __future__ import annotations

import hashlib
from collections import deque
from dataclasses import dataclass

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from server.db.models import AdminAccount, AdminSession
from server.security import new_token

HASHER = PasswordHasher()
MIN_PASSWORD = 10
"""Characters a dashboard password needs at least."""


@dataclass(frozen=True)
class Admin:
    """The researcher behind a dashboard request, and the CSRF token of their session."""

    id: int
    username: str
    csrf_token: str


def create_admin(session: Session, username: str, password: str) -> AdminAccount:
    """A new account; ValueError if the name is taken or the password too short."""
    username = username.strip()
    if not username:
        raise ValueError("username: must not be empty")
    if len(password) < MIN_PASSWORD:
        raise ValueError(f"password: needs at least {MIN_PASSWORD} characters")
    if session.scalar(select(AdminAccount.id).where(AdminAccount.username == username)):
        raise ValueError(f"username: an account called {username!r} exists already")
    account = AdminAccount(username=username, password_hash=HASHER.hash(password))
    session.add(account)
    session.flush()
    return account


def check_password(session: Session, username: str, password: str) -> AdminAccount | None:
    """The account if ``password`` is its password, else None (also for unknown names)."""
    account = session.scalar(select(AdminAccount).where(AdminAccount.username == username))
    if account is None:
        # Hash anyway so that an unknown name takes as long as a wrong password.
        HASHER.hash(password)
        return None
    try:
        HASHER.verify(account.password_hash, password)
    except (VerificationError, InvalidHashError):
        return None
    if HASHER.check_needs_rehash(account.password_hash):
        account.password_hash = HASHER.hash(password)
    return account


def token_hash(token: str) -> str:
    """What the database keeps of a session cookie: a stolen table opens no session."""
    return hashlib.sha256(token.encode()).hexdigest()


def open_session(session: Session, account_id: int, now: float, lifetime_s: float) -> str:
    """Start a dashboard session; returns the cookie value."""
    token = new_token()
    session.add(
        AdminSession(
            admin_id=account_id,
            token_hash=token_hash(token),
            csrf_token=new_token(),
            expires_at=now + lifetime_s,
        )
    )
    session.execute(delete(AdminSession).where(AdminSession.expires_at <= now))
    return token


def admin_by_cookie(session: Session, token: str, now: float) -> Admin | None:
    """The admin whose unexpired session has cookie ``token``."""
    row = session.execute(
        select(AdminSession, AdminAccount)
        .join(AdminAccount, AdminAccount.id == AdminSession.admin_id)
        .where(AdminSession.token_hash == token_hash(token))
    ).first()
    if row is None or row[0].expires_at <= now:
        return None
    return Admin(row[1].id, row[1].username, row[0].csrf_token)


def close_session(session: Session, token: str) -> None:
    """End the session with cookie ``token``."""
    session.execute(delete(AdminSession).where(AdminSession.token_hash == token_hash(token)))


class LoginLimiter:
    """Failed logins per client address in a sliding window; too many block further tries."""

    def __init__(self, attempts: int, window_s: float) -> None:
        self.attempts = attempts
        self.window_s = window_s
        self._failures: dict[str, deque[float]] = {}

    def _recent(self, client: str, now: float) -> deque[float]:
        failures = self._failures.setdefault(client, deque())
        while failures and failures[0] <= now - self.window_s:
            failures.popleft()
        return failures

    def blocked(self, client: str, now: float) -> float:
        """Seconds until ``client`` may try again (0: now)."""
        failures = self._recent(client, now)
        if len(failures) < self.attempts:
            return 0.0
        return failures[0] + self.window_s - now

    def failed(self, client: str, now: float) -> None:
        """Count a failed login of ``client``."""
        self._recent(client, now).append(now)

    def succeeded(self, client: str) -> None:
        """Forget ``client``'s failures."""
        self._failures.pop(client, None)
