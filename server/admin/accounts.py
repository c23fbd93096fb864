"""Dashboard accounts and login sessions: argon2 password hashes, hashed session cookies."""

from __future__ import annotations

import hashlib
import unicodedata
from dataclasses import dataclass

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from server.admin.passwords import check_new_password, normal_username, username_key
from server.db.models import AdminAccount, AdminSession
from server.security import new_token

HASHER = PasswordHasher()


@dataclass(frozen=True)
class Admin:
    """The researcher behind a dashboard request, and the CSRF token of their session."""

    id: int
    username: str
    csrf_token: str


def create_admin(session: Session, username: str, password: str) -> AdminAccount:
    """A new account; ValueError naming the fault if the name is taken or not allowed, or the
    password too weak (``server.admin.passwords``)."""
    username = normal_username(username)
    check_new_password(password, username)
    if find_account(session, username) is not None:
        raise ValueError(
            f"username: an account called {username!r} exists already (names ignore case)"
        )
    account = AdminAccount(username=username, password_hash=HASHER.hash(password))
    session.add(account)
    session.flush()
    return account


def find_account(session: Session, username: str) -> AdminAccount | None:
    """The account called ``username``, whatever its case (an exact match first)."""
    key = username_key(username)
    found = session.scalars(
        select(AdminAccount).where(func.lower(AdminAccount.username) == key)
    ).all()
    exact = unicodedata.normalize("NFKC", username).strip()
    return next((a for a in found if a.username == exact), found[0] if found else None)


def verify_password(password_hash: str | None, password: str) -> tuple[bool, str | None]:
    """Whether ``password`` matches ``password_hash``, and its new hash if the parameters have
    changed since. Slow on purpose (argon2): run it on ``PasswordChecks``, never on the
    database thread. None (no such account) hashes anyway, to take as long."""
    if password_hash is None:
        HASHER.hash(password)
        return False, None
    try:
        HASHER.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False, None
    if HASHER.check_needs_rehash(password_hash):
        return True, HASHER.hash(password)
    return True, None


def check_password(session: Session, username: str, password: str) -> AdminAccount | None:
    """The account if ``password`` is its password, else None (for scripts and tests: it
    hashes in the caller's thread; the login route uses ``verify_password`` elsewhere)."""
    account = find_account(session, username)
    matches, _ = verify_password(account.password_hash if account else None, password)
    return account if matches else None


def finish_login(
    session: Session,
    account_id: int,
    new_hash: str | None,
    now: float,
    lifetime_s: float,
) -> str:
    """After a matching password: store its new hash if any, open a session; the cookie."""
    if new_hash is not None:
        account = session.get(AdminAccount, account_id)
        if account is not None:
            account.password_hash = new_hash
    return open_session(session, account_id, now, lifetime_s)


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
