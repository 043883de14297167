"""Participant requests served in the order of what a participant waits for.

One server process runs one Python thread at a time. When hundreds of participants act at
once (a class that starts together), every request in the threadpool shares that one CPU
with every other: forty running requests each go at a fortieth of the speed, and a score
check, which the participant waits on while moving the sliders, takes as long as the events
of everyone. :class:`RequestOrder` lets at most ``at_once`` requests of the participant API
into the app at a time; the others wait at the door, without CPU, and the next to go in is
the one that the participant waits for most (:func:`rank_of`):

0. a score check: the guided trial's number, asked for while the sliders move;
1. the other writes a page waits on: the consent, a submission, an answered questionnaire,
   going on after a replay;
2. the reads that show the next step: the participant's state, a trajectory, the learnt
   movement;
3. the writes a page sends and never waits on: its events and the saved sliders or answers.

Within a rank the first to arrive goes first, and nothing is dropped or refused: a waiting
request only starts later. The experimenter's API, the pages, the static files and
``/healthz`` are not held.

A request that has been in the app for longer than ``stall_seconds`` waits on the database,
not on the CPU: a lock another process holds, a server that does not answer. While one
does, the door stays open, so that a database fault is answered within its own bounded time
(the busy timeout, the connect timeout) as it would be without this, not after the faults of
every request queued before it.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import threading
import time
from dataclasses import dataclass, field

from starlette.types import ASGIApp, Receive, Scope, Send

SCORE_CHECK = 0
AWAITED_WRITE = 1
AWAITED_READ = 2
BACKGROUND_WRITE = 3

# The participant's writes that no page waits for (static/js/api.js sends events from a
# queue, static/js/drafts.js saves the sliders and answers after a pause).
_BACKGROUND = frozenset(
    {("POST", "/api/participants/me/events"), ("PUT", "/api/participants/me/draft")}
)
_ANSWER_DRAFTS = "/api/participants/me/answers/"
_READS = frozenset({"GET", "HEAD", "OPTIONS"})

# The key of the request's scope state that says how long it waited at the door [s].
WAITED_SECONDS = "teachlab_waited_seconds"

# SQLite runs in the server's process: its requests spend their time on the CPU, and its
# writes go one at a time anyway. A PostgreSQL request waits on the network for much of its
# time, in which others can run.
SQLITE_AT_ONCE = 1
OTHER_AT_ONCE = 8
# No participant request runs this long on the CPU alone: a submission's simulation and
# fit take some 20 ms, a few times that under load.
STALL_SECONDS = 0.5


def default_at_once(database_url: str) -> int:
    """How many participant requests a server on ``database_url`` lets in at a time."""
    return SQLITE_AT_ONCE if database_url.startswith("sqlite") else OTHER_AT_ONCE


def rank_of(method: str, path: str) -> int | None:
    """The rank of a request (0 goes first), or None for one that is never held."""
    if not path.startswith("/api/") or path.startswith("/api/admin"):
        return None
    if (method, path) in _BACKGROUND or (method == "PUT" and path.startswith(_ANSWER_DRAFTS)):
        return BACKGROUND_WRITE
    if method == "POST" and path == "/api/participants/me/score":
        return SCORE_CHECK
    return AWAITED_READ if method in _READS else AWAITED_WRITE


@dataclass(order=True)
class _Waiter:
    rank: int
    arrival: int
    future: asyncio.Future[None] = field(compare=False)
    let_in: bool = field(default=False, compare=False)
    gone: bool = field(default=False, compare=False)  # its request was cancelled


def _resolve(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)


class RequestOrder:
    """ASGI middleware: at most ``at_once`` participant requests in the app, the rest let
    in by rank, then by arrival; the door opens while one has run ``stall_seconds``.

    A server has one event loop; a test's clients may each run one in a thread of their
    own, so the counts are kept under a lock and a waiter on another loop is woken on it.
    """

    def __init__(self, app: ASGIApp, at_once: int, stall_seconds: float = STALL_SECONDS) -> None:
        if at_once < 1:
            raise ValueError(f"at_once must be at least 1, not {at_once}")
        self.app = app
        self.at_once = at_once
        self.stall_seconds = stall_seconds
        self.running = 0
        self.stalled = 0
        self._waiting: list[_Waiter] = []
        self._arrivals = itertools.count()
        self._lock = threading.Lock()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        rank = rank_of(scope["method"], scope["path"]) if scope["type"] == "http" else None
        if rank is None:
            await self.app(scope, receive, send)
            return
        arrived = time.monotonic()
        if await self._enter(rank):
            # What the request did happened when it reached the server, not when it went
            # in: the participant API's "now" (app.routes.api.request_time) goes back by
            # the wait.
            scope.setdefault("state", {})[WAITED_SECONDS] = time.monotonic() - arrived
        stalled = False

        def stall() -> None:
            nonlocal stalled
            with self._lock:
                stalled = True
                self.stalled += 1
                self._let_in()

        timer = asyncio.get_running_loop().call_later(self.stall_seconds, stall)
        try:
            await self.app(scope, receive, send)
        finally:
            timer.cancel()
            with self._lock:
                if stalled:
                    self.stalled -= 1
                self.running -= 1
                self._let_in()

    async def _enter(self, rank: int) -> bool:
        """Go in, once the door lets this request in; whether it had to wait."""
        with self._lock:
            if self._door_open() and not self._waiting:
                self.running += 1
                return False
            waiter = _Waiter(rank, next(self._arrivals), asyncio.get_running_loop().create_future())
            heapq.heappush(self._waiting, waiter)
            self._let_in()  # those ahead may all have been cancelled
        try:
            await waiter.future  # _let_in counts the request as running when it lets it in
        except asyncio.CancelledError:
            with self._lock:
                waiter.gone = True
                if waiter.let_in:
                    self.running -= 1
                    self._let_in()
            raise
        return True

    def _door_open(self) -> bool:
        return self.stalled > 0 or self.running < self.at_once

    def _let_in(self) -> None:
        """Let waiters in while the door is open (called with the lock held)."""
        while self._waiting and self._door_open():
            waiter = heapq.heappop(self._waiting)
            if waiter.gone:
                continue
            waiter.let_in = True
            self.running += 1
            loop = waiter.future.get_loop()
            if _running_loop() is loop:
                _resolve(waiter.future)
            else:
                loop.call_soon_threadsafe(_resolve, waiter.future)


def _running_loop() -> asyncio.AbstractEventLoop | None:
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None
