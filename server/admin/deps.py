"""What every dashboard route depends on: ``CurrentAdmin``, with its CSRF check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request

from server.admin.accounts import Admin, admin_by_cookie
from server.admin.password_checks import PasswordChecks
from server.deps import DbDep, SettingsDep

COOKIE = "coachable_admin"
CSRF_HEADER = "X-CSRF-Token"
CSRF_FIELD = "csrf_token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
LOGIN = "/admin/login"


def now(request: Request) -> float:
    """Seconds on the server's clock."""
    return request.app.state.clock.now()


def refuse(request: Request) -> HTTPException:
    """401 for the API; a redirect to the login for the pages."""
    if request.url.path.startswith("/api/"):
        return HTTPException(401, "log in to the dashboard first")
    return HTTPException(303, "log in first", headers={"Location": LOGIN})


async def sent_csrf(request: Request) -> str:
    """The CSRF token a request carries: the header, else the form field."""
    header = request.headers.get(CSRF_HEADER)
    if header:
        return header
    content_type = request.headers.get("content-type", "")
    if content_type.startswith(("application/x-www-form-urlencoded", "multipart/form-data")):
        value = (await request.form()).get(CSRF_FIELD)
        return value if isinstance(value, str) else ""
    return ""


async def current_admin(request: Request, db: DbDep) -> Admin:
    """The logged-in admin; a state-changing request must also carry the session's CSRF token."""
    token = request.cookies.get(COOKIE)
    admin = None if not token else await db.run(admin_by_cookie, token, now(request))
    if admin is None:
        raise refuse(request)
    if request.method not in SAFE_METHODS and not hmac.compare_digest(
        (await sent_csrf(request)).encode(), admin.csrf_token.encode()
    ):
        raise HTTPException(403, "the request's CSRF token does not match the session")
    return admin


CurrentAdmin = Annotated[Admin, Depends(current_admin)]


def password_checks(request: Request, settings: SettingsDep) -> PasswordChecks:
    """The app's hashing threads for logins (one set per server process)."""
    checks = getattr(request.app.state, "password_checks", None)
    if checks is None:
        checks = PasswordChecks(settings.login_hash_threads, settings.login_hash_queue)
        request.app.state.password_checks = checks
    return checks


PasswordChecksDep = Annotated[PasswordChecks, Depends(password_checks)]
