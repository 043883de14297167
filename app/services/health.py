"""Whether the database works: the ``/healthz`` probe and the record of a database fault.

A database fault (PostgreSQL gone, a SQLite file locked by another program past the busy
timeout, a full disk) is not a bug of the request that met it: every request answers 503
with ``Retry-After`` and says what is wrong, and the participant's page retries. The
server's log says so once when the fault starts and once when it ends
(:class:`DatabaseFaults`), not once a request: a hundred participants retrying every few
seconds would bury the one line that matters.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
import time
from dataclasses import dataclass
from enum import StrEnum

from sqlalchemy import Engine, select
from sqlalchemy.exc import DBAPIError, DisconnectionError, SQLAlchemyError
from sqlalchemy.exc import TimeoutError as PoolTimeoutError

from app.db import reading
from app.models import Participant

logger = logging.getLogger(__name__)

#: What a 503 asks the client to wait before it tries again [s].
RETRY_AFTER_SECONDS = 3

#: The exceptions that mean "the database cannot serve", not "this request is wrong".
DATABASE_FAULTS: tuple[type[Exception], ...] = (
    DBAPIError,  # narrowed by database_fault(): an IntegrityError stays a bug
    DisconnectionError,
    PoolTimeoutError,
    sqlite3.OperationalError,  # raised as is by app.db's in-process writer queue
)


class FaultKind(StrEnum):
    UNREACHABLE = "unreachable"
    LOCKED = "locked"
    FULL = "full"


# What the participant's page and the dashboard show (no host, user or path in it).
_CLIENT_DETAIL = {
    FaultKind.UNREACHABLE: "The study's database does not answer right now.",
    FaultKind.LOCKED: "The study's database is locked by another program right now.",
    FaultKind.FULL: "The study's database cannot store anything: its disk is full.",
}
_NOTHING_SAVED = " Nothing of this request was saved; please try again in a moment."

# What the server's log says the server does about it.
_SERVER_ACTION = (
    f"every request that needs it answers 503 with Retry-After: {RETRY_AFTER_SECONDS} "
    "until it works again"
)


@dataclass(frozen=True)
class DatabaseFault:
    """One failure of the database, as the client and the log are told of it."""

    kind: FaultKind
    #: The driver's own message (hosts, paths): for the log only.
    cause: str

    @property
    def detail(self) -> str:
        return _CLIENT_DETAIL[self.kind] + _NOTHING_SAVED

    @property
    def summary(self) -> str:
        return _CLIENT_DETAIL[self.kind]


_WRONG_REQUEST_ERRORS = ("IntegrityError", "DataError", "ProgrammingError", "NotSupportedError")


def database_fault(exc: BaseException) -> DatabaseFault | None:
    """The fault ``exc`` reports, or None when it is not one (a constraint, a bad query)."""
    if not isinstance(exc, DATABASE_FAULTS):
        return None
    if isinstance(exc, DBAPIError) and type(exc).__name__ in _WRONG_REQUEST_ERRORS:
        return None
    original = getattr(exc, "orig", None) or exc
    message = str(original).strip()
    cause = f"{type(original).__name__}: {message.splitlines()[0] if message else 'no message'}"
    text = message.lower()
    sqlstate = getattr(original, "sqlstate", None) or ""
    if "disk is full" in text or "no space left" in text or sqlstate.startswith("53"):
        return DatabaseFault(FaultKind.FULL, cause)
    if "database is locked" in text or "database table is locked" in text:
        return DatabaseFault(FaultKind.LOCKED, cause)
    return DatabaseFault(FaultKind.UNREACHABLE, cause)


class DatabaseFaults:
    """The fault the database is in now, if any; logs its start and its end, once each.

    A fault ends with the first request that shows the database works again: any
    successful read ends "unreachable", but only a successful write ends "locked" or
    "full" (reads go on working while the disk is full).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._current: DatabaseFault | None = None
        self._since = 0.0

    @property
    def current(self) -> DatabaseFault | None:
        return self._current

    def failed(self, fault: DatabaseFault) -> None:
        with self._lock:
            if self._current is not None and self._current.kind == fault.kind:
                return
            self._current = fault
            self._since = time.monotonic()
        logger.error("database fault: %s (%s); %s", fault.summary, fault.cause, _SERVER_ACTION)

    def worked(self, *, wrote: bool) -> None:
        current = self._current
        if current is None or (not wrote and current.kind != FaultKind.UNREACHABLE):
            return
        with self._lock:
            if self._current is not current:
                return
            self._current = None
            lasted = time.monotonic() - self._since
        logger.warning(
            "database fault over: the database works again after %.1f s (%s); "
            "requests are served again",
            lasted,
            current.summary,
        )


def database_problem(engine: Engine, faults: DatabaseFaults) -> str | None:
    """None when the database works, else what is wrong (for ``GET /healthz``).

    A read of the participant table must succeed; reading a study table rather than
    ``SELECT 1`` also catches a database that was never migrated (or an empty file SQLite
    created in the wrong folder). The read takes no write lock, so a health probe never
    queues behind a submission. A write fault that no successful write has ended yet
    (locked, full) makes the server unhealthy too, though reads still work. The driver's
    own message is logged, not returned: it can name hosts and users.
    """
    try:
        with reading(engine).connect() as connection:
            connection.execute(select(Participant.id).limit(1)).all()
    except SQLAlchemyError as exc:
        fault = database_fault(exc) or DatabaseFault(FaultKind.UNREACHABLE, repr(exc))
        faults.failed(fault)
        return f"the database does not answer ({type(exc).__name__})"
    faults.worked(wrote=False)
    current = faults.current
    return None if current is None else current.summary
