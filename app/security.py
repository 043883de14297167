"""Defences every request goes through: the security headers and the cross-site check.

- Every response carries a Content-Security-Policy that allows scripts and styles only
  from this site's own files (no inline script, no CDN, no framing), ``nosniff`` and a
  Referrer-Policy that keeps addresses on this site.
- A request that changes state (POST, PUT, PATCH, DELETE) and carries the participant's or
  the experimenter's cookie must come from this site's own pages: its ``Origin`` must be
  this server's (or, lacking one, ``Sec-Fetch-Site`` must not say another site), else 403.
  SameSite cookies already stop most cross-site requests; this check also stops a sibling
  subdomain and browsers without SameSite. A Bearer-token client sends no cookie, so the
  check never concerns it.

The rate limits of sign-in and score checks are route dependencies (``app.rate_limit``).
"""

from __future__ import annotations

from urllib.parse import urlsplit

from fastapi import FastAPI, status
from fastapi.responses import JSONResponse
from starlette.datastructures import URL, Headers
from starlette.requests import cookie_parser
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.config import Settings
from app.routes.api import PARTICIPANT_COOKIE
from app.services.admin_auth import ADMIN_COOKIE

CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "object-src 'none'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
)
SECURITY_HEADERS = {
    "x-content-type-options": "nosniff",
    # Not no-referrer: browsers then send "Origin: null" on same-site form posts.
    "referrer-policy": "same-origin",
    "x-frame-options": "DENY",
    "cross-origin-opener-policy": "same-origin",
}
# A year, as browsers' preload lists ask; only ever sent over HTTPS.
HSTS = "max-age=31536000"

STATE_CHANGING_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
SESSION_COOKIES = (PARTICIPANT_COOKIE, ADMIN_COOKIE)
# What a browser's Sec-Fetch-Site says when the request was started by this site or by the
# user (typing the address); "same-site" is another origin and refused like "cross-site".
OWN_FETCH_SITES = frozenset({"same-origin", "none"})


def _encoded(headers: dict[str, str]) -> tuple[tuple[bytes, bytes], ...]:
    return tuple(
        (name.encode("latin-1"), value.encode("latin-1")) for name, value in headers.items()
    )


# Encoded once: they go out with every response.
_PAGE_HEADERS = _encoded({"content-security-policy": CONTENT_SECURITY_POLICY, **SECURITY_HEADERS})
_HSTS_HEADER = _encoded({"strict-transport-security": HSTS})


class SecurityHeaders:
    """Add the security headers to every response (pages, API, static files, errors).

    A header the route set itself is kept, so a page can tighten its own policy.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        extra = _PAGE_HEADERS
        if scope.get("scheme") == "https":
            extra += _HSTS_HEADER

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", ()))
                present = {name.lower() for name, _ in headers}
                headers.extend(pair for pair in extra if pair[0] not in present)
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_with_headers)


def site_origins(scope: Scope, public_url: str | None) -> set[str]:
    """This server's origins: the one the request was addressed to and the public URL's."""
    url = URL(scope=scope)
    origins = {f"{url.scheme}://{url.netloc}"}
    if public_url:
        parts = urlsplit(public_url)
        origins.add(f"{parts.scheme}://{parts.netloc}")
    return origins


class CrossSiteGuard:
    """403 for a state-changing request with a session cookie from another site's page."""

    def __init__(self, app: ASGIApp, public_url: str | None) -> None:
        self.app = app
        self.public_url = public_url

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in STATE_CHANGING_METHODS:
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        cookie = headers.get("cookie", "")
        # Parse the cookies only when one of ours may be among them (most requests: no).
        carries_session = any(name in cookie for name in SESSION_COOKIES) and any(
            name in cookie_parser(cookie) for name in SESSION_COOKIES
        )
        if not carries_session:
            await self.app(scope, receive, send)
            return
        origin = headers.get("origin")
        own = site_origins(scope, self.public_url)
        if origin is not None:
            allowed = origin in own
            seen = origin
        else:
            fetch_site = headers.get("sec-fetch-site", "same-origin")
            allowed = fetch_site in OWN_FETCH_SITES
            seen = f"Sec-Fetch-Site {fetch_site}"
        if allowed:
            await self.app(scope, receive, send)
            return
        detail = (
            "cross-site request refused: a request that changes anything with the study's "
            f"cookie must come from this site ({', '.join(sorted(own))}), not from {seen}"
        )
        refusal = JSONResponse({"detail": detail}, status_code=status.HTTP_403_FORBIDDEN)
        await refusal(scope, receive, send)


def install_security(app: FastAPI, settings: Settings) -> None:
    """Add the headers and the cross-site check around ``app``.

    Call it after every other middleware so that its headers reach every response,
    413s and 403s included.
    """
    app.add_middleware(CrossSiteGuard, public_url=settings.public_url)
    app.add_middleware(SecurityHeaders)
