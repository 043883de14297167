"""Per-client rate limits as route dependencies, with a clear 429 and ``Retry-After``.

A limit is sized by a setting (requests a minute) and keyed by the client's address, and
optionally by the credential the request carries, so that participants behind one address
(a lab, a university's NAT) each get their own allowance. The counts live in the process:
with several workers each counts on its own, which multiplies the allowance by the number
of workers but never refuses an honest client.
"""

from __future__ import annotations

import hashlib
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from fastapi import HTTPException, Request, status

from app.config import Settings
from app.schemas import ErrorMessage
from app.services.admin_auth import SlidingWindowLimiter
from app.services.participants import ENROLMENT_REPEAT_WINDOW

WINDOW_SECONDS = 60.0
#: Repeats of one admitted enrolment (its answer lost) let through a minute beyond the limit.
ENROLMENT_REPEATS_PER_MINUTE = 3
#: Admitted enrolment keys remembered at most (the oldest are forgotten first).
ENROLMENT_KEYS_KEPT = 10_000
_REPEAT_SECONDS = ENROLMENT_REPEAT_WINDOW.total_seconds()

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
        if retry_after is not None:
            raise self.refusal(request, retry_after)

    def refusal(self, request: Request, retry_after: float) -> HTTPException:
        """The 429 that says what was counted, the allowance and when to try again."""
        return too_many(self.what, self.allowance(request.app.state.settings), retry_after)


def too_many(what: str, allowance: int, retry_after: float) -> HTTPException:
    """429 ``too many <what>: at most <allowance> a minute; try again in <s> s``."""
    seconds = max(1, round(retry_after))
    return HTTPException(
        status.HTTP_429_TOO_MANY_REQUESTS,
        detail=f"too many {what}: at most {allowance} a minute; try again in {seconds} s",
        headers={"Retry-After": str(seconds)},
    )


class _AdmittedEnrolments:
    """The enrolment keys the limit let through lately (their digests, with the time), and
    the allowance of repeats per key."""

    def __init__(self) -> None:
        self.since: OrderedDict[str, float] = OrderedDict()
        self.repeats = SlidingWindowLimiter(ENROLMENT_REPEATS_PER_MINUTE, WINDOW_SECONDS)

    def admitted_lately(self, digest: str, now: float) -> bool:
        since = self.since.get(digest)
        return since is not None and now - since <= _REPEAT_SECONDS

    def admit(self, digest: str, now: float) -> None:
        self.since[digest] = now
        self.since.move_to_end(digest)
        while len(self.since) > ENROLMENT_KEYS_KEPT:
            self.since.popitem(last=False)


class EnrolmentRateLimit(ClientRateLimit):
    """At most ``settings.enrolments_per_minute`` enrolments a minute per client address.

    A consent request sent again with the same ``enrolment_key`` after its enrolment was
    stored (its answer was lost on the way) makes no new participant: it is not counted
    again, so that a browser in a busy lab room is not refused the participant it already
    has. Those repeats have their own small allowance per key
    (:data:`ENROLMENT_REPEATS_PER_MINUTE`), so a key cannot be replayed without bound. A key
    counts as admitted only once the route reports its enrolment stored (:meth:`stored`):
    the tries a database outage answered 503 stored nothing, so the page's retries of them
    are first tries, however many the outage takes. The admitted keys are remembered in the
    process for :data:`ENROLMENT_REPEAT_WINDOW` (by their digest); after a restart, or on
    another worker, a repeat counts as an enrolment.
    """

    def __init__(self) -> None:
        super().__init__("enrolments from this address", "enrolments_per_minute")

    @staticmethod
    def _admitted(request: Request) -> _AdmittedEnrolments:
        # Kept in the app's state, as the limiters are, so that each app counts afresh.
        state = request.app.state
        if not hasattr(state, "admitted_enrolments"):
            state.admitted_enrolments = _AdmittedEnrolments()
        admitted: _AdmittedEnrolments = state.admitted_enrolments
        return admitted

    @staticmethod
    def _digest(enrolment_key: str) -> str:
        return hashlib.sha256(enrolment_key.encode()).hexdigest()

    def check(self, request: Request, enrolment_key: str | None) -> None:
        """Count an enrolment from ``request``'s address unless it repeats a key whose
        enrolment was stored lately; 429 beyond the allowance (of the address, or of the
        key's repeats)."""
        if enrolment_key is None:
            self(request)
            return
        digest = self._digest(enrolment_key)
        admitted = self._admitted(request)
        if admitted.admitted_lately(digest, time.monotonic()):
            retry_after = admitted.repeats.hit(digest)
            if retry_after is not None:
                raise too_many("repeats of this consent", ENROLMENT_REPEATS_PER_MINUTE, retry_after)
            return
        self(request)

    def stored(self, request: Request, enrolment_key: str | None) -> None:
        """Admit ``enrolment_key``: its enrolment is stored, so a copy of the request from now
        on repeats it (a repeat already admitted keeps the time of its first admission)."""
        if enrolment_key is None:
            return
        digest = self._digest(enrolment_key)
        admitted = self._admitted(request)
        now = time.monotonic()
        if not admitted.admitted_lately(digest, now):
            admitted.admit(digest, now)
