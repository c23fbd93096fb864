"""Logging in and out of the dashboard."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import RedirectResponse, Response
from sqlalchemy.orm import Session

from server.admin.accounts import close_session, finish_login
from server.admin.deps import COOKIE, CurrentAdmin, PasswordChecksDep, now
from server.admin.login_limit import LoginLimit, claim_attempt, forget_attempt
from server.admin.templates import page
from server.deps import DbDep, SettingsDep
from server.security import new_token

LOGIN_CSRF = "coachable_login_csrf"
"""The double-submit cookie of the login form (there is no session yet to hold a token)."""

BUSY_S = 5
"""Seconds a login refused because every hashing place is taken is asked to wait."""

router = APIRouter(tags=["admin"])


def client_address(request: Request) -> str:
    """Who is trying to log in, for the rate limit."""
    return (request.client.host if request.client else "unknown")[:64]


@router.get("/admin/login", include_in_schema=False)
async def login_form(settings: SettingsDep) -> Response:
    """The login form, with a fresh double-submit CSRF token."""
    token = new_token()
    response = page("login.html", csrf_token=token)
    response.set_cookie(
        LOGIN_CSRF, token, httponly=True, samesite="lax", secure=settings.behind_tls, path="/admin"
    )
    return response


@router.post("/admin/login", include_in_schema=False)
async def login(
    request: Request,
    db: DbDep,
    settings: SettingsDep,
    checks: PasswordChecksDep,
    username: Annotated[str, Form()],
    password: Annotated[str, Form()],
    csrf_token: Annotated[str, Form()] = "",
) -> Response:
    """Check the password; on success set the session cookie and go to the dashboard.

    In this order, each step refusing before the next costs anything: the form's CSRF token, a
    place among the logins being checked (429 when all are taken), the limit of attempts per
    address and per account (429, the attempt counted before any hashing), the password, hashed
    on ``PasswordChecks``' threads and never on the database thread.
    """
    cookie = request.cookies.get(LOGIN_CSRF, "")
    if not cookie or not hmac.compare_digest(cookie.encode(), csrf_token.encode()):
        raise HTTPException(403, "the login form's CSRF token does not match; reload the form")
    t = now(request)
    limit = LoginLimit(settings.login_attempts, settings.login_window_s)
    with checks.admit() as place:
        if place is None:
            return refused(csrf_token, BUSY_S, "the server is checking many logins right now")
        claim = await db.run(claim_attempt, client_address(request), username, t, limit)
        if claim.wait > 0:
            return refused(csrf_token, claim.wait, "too many failed logins")
        matches, new_hash = await place.verify(claim.password_hash, password)
    if not matches or claim.account_id is None or claim.attempt_id is None:
        return page("login.html", 401, csrf_token=csrf_token, error="wrong name or password")
    lifetime = settings.admin_session_hours * 3600
    token = await db.run(logged_in, claim.attempt_id, claim.account_id, new_hash, t, lifetime)
    response = RedirectResponse("/admin", status_code=303)
    response.set_cookie(
        COOKIE,
        token,
        max_age=int(lifetime),
        httponly=True,
        samesite="lax",
        secure=settings.behind_tls,
        path="/",
    )
    response.delete_cookie(LOGIN_CSRF, path="/admin")
    return response


def logged_in(
    session: Session,
    attempt_id: int,
    account_id: int,
    new_hash: str | None,
    now: float,
    lifetime_s: float,
) -> str:
    """One transaction after a matching password: the attempt no longer counts, a new hash is
    stored if the parameters changed, a session opens; returns its cookie."""
    forget_attempt(session, attempt_id)
    return finish_login(session, account_id, new_hash, now, lifetime_s)


def refused(csrf_token: str, wait_s: float, reason: str) -> Response:
    """The login form again with 429: why, and when to try again (also as ``Retry-After``)."""
    seconds = int(wait_s) + 1
    response = page(
        "login.html",
        429,
        csrf_token=csrf_token,
        error=f"{reason}; nothing was checked. Try again in {seconds} s.",
    )
    response.headers["Retry-After"] = str(seconds)
    return response


@router.post("/admin/logout", include_in_schema=False)
async def logout(request: Request, admin: CurrentAdmin, db: DbDep) -> Response:
    """End the session."""
    await db.run(close_session, request.cookies.get(COOKIE, ""))
    response = RedirectResponse("/admin/login", status_code=303)
    response.delete_cookie(COOKIE, path="/")
    return response
