"""What the server does for the safety of every browser that talks to it, in one ASGI middleware.

``SecurityMiddleware`` wraps the whole app. It is plain ASGI (no ``BaseHTTPMiddleware``), so the
live WebSocket and streamed responses pass through untouched. On every HTTP response it adds:

- ``Content-Security-Policy``: scripts, styles, images and connections from this server only
  (plus the live WebSocket), no framing, no plugins, forms post back here only;
- ``X-Content-Type-Options: nosniff``, ``X-Frame-Options: DENY``, ``Referrer-Policy:
  same-origin`` (a study link's ``pid`` never leaves the site), a ``Permissions-Policy`` that
  turns off camera, microphone and location, and ``Cross-Origin-Opener-Policy``;
- ``Cache-Control: no-store`` on the dashboard and the API (no study data in a shared cache);
- ``Strict-Transport-Security`` when ``settings.behind_tls``;
- ``HttpOnly`` and ``SameSite=Lax`` on every cookie that does not choose otherwise, and
  ``Secure`` on every cookie behind TLS;
- a relative ``Location`` for a redirect that Starlette built from the ``Host`` header (trailing
  slashes, ``/static``): the policy and the redirects never take a name from the request.

Before any route runs it refuses two kinds of request: a path that climbs or escapes through
``..``, ``.``, ``//``, a backslash or a NUL, plain or percent-encoded (400); and a
state-changing request that the browser marks as sent by another site (``Sec-Fetch-Site``),
which is the participants' CSRF protection on top of their ``SameSite`` cookie (403). An
unexpected error gets its plain 500 here, with the headers, instead of outside the middleware.
"""

from __future__ import annotations

import base64
import hashlib
import re
import secrets
from collections.abc import Awaitable, Callable, Mapping, MutableMapping
from typing import Any
from urllib.parse import unquote, urlsplit

from server.settings import Settings

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

TOKEN_BYTES = 32
"""Random bytes in every secret the server hands out (256 bits; 128 would be enough)."""
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
HSTS = "max-age=31536000"
"""One year; no ``includeSubDomains``, since a lab's other hosts are not ours to decide."""
MATPLOTLIB_SVG_STYLE = "*{stroke-linejoin: round; stroke-linecap: butt}"
"""The one ``<style>`` element of matplotlib's SVG charts, inlined on the results page."""
API_DOCS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc"})
"""FastAPI's interactive API documentation, which loads Swagger UI and ReDoc from a CDN."""

_HOST = re.compile(r"[A-Za-z0-9.\-]+(:\d{1,5})?|\[[0-9A-Fa-f:.]+\](:\d{1,5})?")


def new_token() -> str:
    """A fresh secret for a cookie, a participant or a form: 256 random bits, URL-safe."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def style_hash(css: str) -> str:
    """The CSP source that allows one inline ``<style>`` element with exactly ``css``."""
    digest = base64.b64encode(hashlib.sha256(css.encode()).digest()).decode()
    return f"'sha256-{digest}'"


PAGE_POLICY: dict[str, str] = {
    "default-src": "'self'",
    "script-src": "'self'",
    "style-src": "'self'",
    "img-src": "'self' data: blob:",
    "connect-src": "'self'",
    "frame-ancestors": "'none'",
    "base-uri": "'none'",
    "form-action": "'self'",
    "object-src": "'none'",
}
"""Every page a participant sees: nothing inline, nothing from elsewhere."""

DASHBOARD_POLICY: dict[str, str] = {
    **PAGE_POLICY,
    # The results page inlines matplotlib's SVG charts, which colour every path with a style
    # attribute; attributes cannot run script, and the one <style> element is allowed by hash.
    "style-src": f"'self' {style_hash(MATPLOTLIB_SVG_STYLE)}",
    "style-src-attr": "'unsafe-inline'",
}
"""The researchers' dashboard (``/admin``)."""

SVG_POLICY: dict[str, str] = {
    "default-src": "'none'",
    "style-src": "'unsafe-inline'",
    "frame-ancestors": "'none'",
}
"""A chart opened as a file: its own styles, never a script."""

API_DOCS_POLICY: dict[str, str] = {
    **PAGE_POLICY,
    "script-src": "'self' 'unsafe-inline' https://cdn.jsdelivr.net",
    "style-src": "'self' 'unsafe-inline' https://cdn.jsdelivr.net https://fonts.googleapis.com",
    "font-src": "'self' https://fonts.gstatic.com",
    "img-src": "'self' data: https://fastapi.tiangolo.com https://cdn.redoc.ly",
    "worker-src": "'self' blob:",
}
"""``/docs`` and ``/redoc``: static pages of FastAPI's with no study data on them."""


def policy_text(directives: Mapping[str, str]) -> str:
    """The ``Content-Security-Policy`` header value of ``directives``."""
    return "; ".join(f"{name} {sources}" for name, sources in directives.items())


def live_origins(settings: Settings) -> str:
    """Where the training page may open its WebSocket: this server, at its public address.

    ``'self'`` covers ``ws:``/``wss:`` in current browsers; the explicit origin is for the
    others. It comes from the settings (``public_url``, else ``host`` and ``port``), never from
    the request's ``Host`` header, which the sender chooses.
    """
    host = urlsplit(settings.base_url).netloc
    if not host or not _HOST.fullmatch(host):
        return "'self'"
    if settings.behind_tls:
        return f"'self' wss://{host}"
    return f"'self' ws://{host} wss://{host}"


def content_security_policy(path: str, content_type: str, settings: Settings) -> str:
    """The policy of the response at ``path`` with ``content_type``."""
    if content_type.startswith("image/svg+xml"):
        return policy_text(SVG_POLICY)
    if path in API_DOCS:
        return policy_text(API_DOCS_POLICY)
    base = DASHBOARD_POLICY if is_dashboard(path) else PAGE_POLICY
    return policy_text({**base, "connect-src": live_origins(settings)})


def relative_location(value: bytes, own: set[str]) -> bytes:
    """A redirect's ``Location`` without scheme and host if it points at this server by a name
    taken from the request (Starlette builds its trailing-slash and directory redirects from the
    ``Host`` header): ``Host: evil.example`` must not send a browser to evil.example."""
    target = urlsplit(value.decode("latin-1"))
    if not target.netloc or target.netloc.lower() not in own:
        return value
    path = target.path or "/"
    relative = path + (f"?{target.query}" if target.query else "")
    # "//evil.example/x" would be absolute again: keep a single leading slash.
    return ("/" + relative.lstrip("/")).encode("latin-1")


def request_hosts(scope: Scope) -> set[str]:
    """The names by which the request reached this server: its ``Host`` header and the address
    it was received on (lower case)."""
    names = set()
    host = header(scope, b"host")
    if host:
        names.add(host.lower())
    server = scope.get("server")
    if server:
        names |= {str(server[0]).lower(), f"{server[0]}:{server[1]}".lower()}
    return names


def is_dashboard(path: str) -> bool:
    """True for the dashboard's pages."""
    return path == "/admin" or path.startswith("/admin/")


def is_private(path: str) -> bool:
    """True for responses no cache may keep: the dashboard and the API."""
    return is_dashboard(path) or path == "/api" or path.startswith("/api/")


def unsafe_path(path: str) -> bool:
    """True for a path with ``.`` or ``..`` segments, ``//``, a backslash or a NUL.

    ``path`` is what the server decoded; decoding it once more catches ``%252e%252e``.
    """
    for candidate in (path, unquote(path)):
        if "\\" in candidate or "\x00" in candidate or "//" in candidate:
            return True
        if any(segment in (".", "..") for segment in candidate.split("/")):
            return True
    return False


def harden_cookie(value: bytes, secure: bool) -> bytes:
    """A ``Set-Cookie`` value with ``HttpOnly`` and ``SameSite`` (and ``Secure`` if asked)."""
    attributes = {part.strip().split(b"=", 1)[0].lower() for part in value.split(b";")[1:]}
    if b"httponly" not in attributes:
        value += b"; HttpOnly"
    if b"samesite" not in attributes:
        value += b"; SameSite=lax"
    if secure and b"secure" not in attributes:
        value += b"; Secure"
    return value


def header(scope: Scope, name: bytes) -> str | None:
    """The request header ``name`` (lower case), decoded as Latin-1."""
    for key, value in scope.get("headers", ()):
        if key == name:
            return value.decode("latin-1")
    return None


class SecurityMiddleware:
    """Security headers on every HTTP response; bad paths and cross-site writes refused."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope.get("path", "")
        own = request_hosts(scope)
        started = False

        async def send_secured(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                message["headers"] = self.secure_headers(path, own, message.get("headers", []))
            await send(message)

        if unsafe_path(path):
            await answer(send_secured, 400, "This path is not allowed.")
        elif scope.get("method", "GET") not in SAFE_METHODS and header(
            scope, b"sec-fetch-site"
        ) in ("cross-site", "same-site"):
            await answer(send_secured, 403, "Requests from other sites may not change anything.")
        else:
            try:
                await self.app(scope, receive, send_secured)
            except Exception:
                # Starlette's plain 500 would be sent outside this middleware, without the
                # headers; send the same answer here unless the app has its own 500 handler.
                if not started and not has_error_handler(scope.get("app")):
                    await answer(send_secured, 500, "Internal Server Error")
                raise  # the server still logs the error

    def secure_headers(
        self, path: str, own: set[str], headers: list[tuple[bytes, bytes]]
    ) -> list[tuple[bytes, bytes]]:
        """The response's headers with the security headers added, its cookies hardened and a
        redirect to this server made relative (``own``: the names the request used)."""
        secure = self.settings.behind_tls
        out = [
            (key, self.rewritten(key.lower(), value, own))
            for key, value in headers
            if not (is_private(path) and key.lower() == b"cache-control")
        ]
        present = {key.lower() for key, _ in out}
        content_type = next(
            (v.decode("latin-1") for k, v in out if k.lower() == b"content-type"), ""
        )
        added = {
            b"content-security-policy": content_security_policy(path, content_type, self.settings),
            b"x-content-type-options": "nosniff",
            b"x-frame-options": "DENY",
            b"referrer-policy": "same-origin",
            b"permissions-policy": "camera=(), microphone=(), geolocation=(), payment=(), usb=()",
            b"cross-origin-opener-policy": "same-origin",
        }
        if is_private(path):
            added[b"cache-control"] = "no-store"
        if secure:
            added[b"strict-transport-security"] = HSTS
        out += [(key, value.encode()) for key, value in added.items() if key not in present]
        return out

    def rewritten(self, key: bytes, value: bytes, own: set[str]) -> bytes:
        """A response header's value as it leaves: cookies hardened, redirects relative."""
        if key == b"set-cookie":
            return harden_cookie(value, self.settings.behind_tls)
        if key == b"location":
            return relative_location(value, own)
        return value


def has_error_handler(app: Any) -> bool:
    """True if ``app`` answers unexpected errors itself (``exception_handler(Exception)``)."""
    handlers = getattr(app, "exception_handlers", {})
    return Exception in handlers or 500 in handlers


async def answer(send: Send, status: int, reason: str) -> None:
    """Answer a request with ``status`` and a one-line plain-text ``reason``."""
    body = reason.encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"text/plain; charset=utf-8"),
                (b"content-length", str(len(body)).encode()),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
