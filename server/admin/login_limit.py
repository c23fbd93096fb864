"""The dashboard's login limit: attempts per client address and per account, in the database.

An attempt is counted when it begins, before its password is hashed, in the same transaction
that decides whether it may go ahead: a burst of simultaneous logins cannot all slip under the
limit, and every server process on the database shares the count. A successful login deletes
its own attempt and nothing else, so logging into one's own account does not clear anyone's
failures; the failures against an account count whichever address they come from.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from sqlalchemy import ColumnElement, delete, select, text
from sqlalchemy.orm import Session

from server.admin.accounts import find_account
from server.admin.passwords import username_key
from server.db.models import LoginAttempt

_LOCK = 0x6C6F67696E
"""The PostgreSQL advisory lock that makes one process's count and insert atomic."""


@dataclass(frozen=True)
class LoginLimit:
    """``attempts`` failed logins per address, and per account, within ``window_s`` seconds."""

    attempts: int
    window_s: float


@dataclass(frozen=True)
class Claim:
    """The outcome of asking to try a password.

    ``wait`` > 0: refused, try again in that many seconds, and nothing to hash. Otherwise the
    attempt ``attempt_id`` is counted, and the password is to be checked against
    ``password_hash`` (None: no such account, hash anyway to take as long).
    """

    wait: float
    attempt_id: int | None = None
    account_id: int | None = None
    password_hash: str | None = None


def account_digest(username: str) -> str:
    """What the limit keeps of a typed name: the SHA-256 of its normalised form."""
    return hashlib.sha256(username_key(username).encode()).hexdigest()


def claim_attempt(
    session: Session, address: str, username: str, now: float, limit: LoginLimit
) -> Claim:
    """Count a login attempt of ``username`` from ``address`` unless either is at the limit."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _LOCK})
    # SQLite: this first write takes the database's write lock until the commit.
    session.execute(delete(LoginAttempt).where(LoginAttempt.t <= now - limit.window_s))
    account = account_digest(username)
    wait = max(
        _wait(session, LoginAttempt.address == address, now, limit),
        _wait(session, LoginAttempt.account == account, now, limit),
    )
    if wait > 0:
        return Claim(wait)
    attempt = LoginAttempt(address=address, account=account, t=now)
    session.add(attempt)
    session.flush()
    found = find_account(session, username)
    if found is None:
        return Claim(0.0, attempt.id)
    return Claim(0.0, attempt.id, found.id, found.password_hash)


def _wait(session: Session, which: ColumnElement[bool], now: float, limit: LoginLimit) -> float:
    """Seconds until the attempts matching ``which`` leave room for one more (0: room now)."""
    times = session.scalars(
        select(LoginAttempt.t).where(which).order_by(LoginAttempt.t.desc()).limit(limit.attempts)
    ).all()
    if len(times) < limit.attempts:
        return 0.0
    return max(times[-1] + limit.window_s - now, 0.001)


def forget_attempt(session: Session, attempt_id: int) -> None:
    """A login succeeded: its own attempt no longer counts."""
    session.execute(delete(LoginAttempt).where(LoginAttempt.id == attempt_id))
