"""Per-client rate limits as route dependencies, with a clear 429 and ``Retry-After``.

A limit is sized by a setting (requests a minute) and keyed by the client's address, and
optionally by the credential the request carries, so that participants behind one address
(a lab, a university's NAT) each get their own allowance. The counts live in the process:
with several workers each counts on its own, which multiplies the allowance by the number
of workers but never refuses an honest client.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

from fastapi import HTTPException, Request, status

from app.config import Settings
from app.schemas import ErrorMessage
from app.services.admin_auth import SlidingWindowLimiter

WINDOW_SECONDS = 60.0

#: The ``responses=`` entry of a limited route, for its OpenAPI description.
RATE_LIMITED: dict[int | str, dict[str, Any]] = {
    429: {
        "model": ErrorMessage,
        "description": "Too many requests from this client this minute; the Retry-After "
        "header says how many seconds to wait.",
    }
}

Credential = Callable[[Request], str | None]


class ClientRateLimit:
    """Route dependency: at most ``settings.<setting>`` requests a minute per client.

    Parameters
    ----------
    what : str
        What is counted, for the message ("score checks", "sign-in attempts").
    setting : str
        The name of the integer setting with the allowance a minute.
    credential : callable, optional
        Gives the request's token; when set, the limit is per address and token.
    """

    def __init__(self, what: str, setting: str, credential: Credential | None = None) -> None:
        self.what = what
        self.setting = setting
        self.credential = credential

    def allowance(self, settings: Settings) -> int:
        return int(getattr(settings, self.setting))

    def _limiter(self, request: Request) -> SlidingWindowLimiter:
        # One limiter per app and limit, made at the first request (the app's settings are
        # known only then), kept in the app's state so that tests get fresh counts per app.
        state = request.app.state
        if not hasattr(state, "rate_limiters"):
            state.rate_limiters = {}
        limiters: dict[str, SlidingWindowLimiter] = state.rate_limiters
        if self.setting not in limiters:
            allowance = self.allowance(state.settings)
            limiters[self.setting] = SlidingWindowLimiter(allowance, WINDOW_SECONDS)
        return limiters[self.setting]

    def key(self, request: Request) -> str:
        """The client's address and, with a credential, its token's digest (never the
        token itself: the limiter's memory holds no secret)."""
        address = request.client.host if request.client else "unknown"
        if self.credential is None:
            return address
        token = self.credential(request)
        digest = hashlib.sha256(token.encode()).hexdigest()[:32] if token else "-"
        return f"{address} {digest}"

    async def dependency(self, request: Request) -> None:
        """The limit as an async route dependency: the counts are in memory, so checking
        them on the event loop spares the request a hop to the threadpool."""
        self(request)

    def __call__(self, request: Request) -> None:
        retry_after = self._limiter(request).hit(self.key(request))
        if retry_after is None:
            return
        seconds = max(1, round(retry_after))
        raise HTTPException(
            status.HTTP_429_TOO_MANY_REQUESTS,
            detail=f"too many {self.what}: at most {self.allowance(request.app.state.settings)} "
            f"a minute; try again in {seconds} s",
            headers={"Retry-After": str(seconds)},
        )
