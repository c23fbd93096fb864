"""Logging in and out of the dashboard."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import RedirectResponse, Response

from server.admin.accounts import check_password, close_session, open_session
from server.admin.deps import COOKIE, CurrentAdmin, LimiterDep, now
from server.admin.templates import page
from server.deps import DbDep, SettingsDep
from server.security import new_token

LOGIN_CSRF = "coachable_login_csrf"
"""The double-submit cookie of the login form (there is no session yet to hold a token)."""

router = APIRouter(tags=["admin"])


def client_address(request: Request) -> str:
    """Who is trying to log in, for the rate limit."""
    return request.client.host if request.client else "unknown"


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
    limiter: LimiterDep,
    username: Annotated[str, Form()],
    password: Annotated[str, Form()],
    csrf_token: Annotated[str, Form()] = "",
) -> Response:
    """Check the password; on success set the session cookie and go to the dashboard."""
    cookie = request.cookies.get(LOGIN_CSRF, "")
    if not cookie or not hmac.compare_digest(cookie.encode(), csrf_token.encode()):
        raise HTTPException(403, "the login form's CSRF token does not match; reload the form")
    client, t = client_address(request), now(request)
    wait = limiter.blocked(client, t)
    if wait > 0:
        raise HTTPException(
            429, "too many failed logins; try again later", {"Retry-After": str(int(wait) + 1)}
        )
    account = await db.run(check_password, username, password)
    if account is None:
        limiter.failed(client, t)
        return page("login.html", 401, csrf_token=csrf_token, error="wrong name or password")
    limiter.succeeded(client)
    lifetime = settings.admin_session_hours * 3600
    token = await db.run(open_session, account.id, t, lifetime)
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


@router.post("/admin/logout", include_in_schema=False)
async def logout(request: Request, admin: CurrentAdmin, db: DbDep) -> Response:
    """End the session."""
    await db.run(close_session, request.cookies.get(COOKIE, ""))
    response = RedirectResponse("/admin/login", status_code=303)
    response.delete_cookie(COOKIE, path="/")
    return response
