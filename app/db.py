"""The database engine, the declarative base and the per-request session.

SQLite is the default: a single file in WAL mode (readers never wait for the writer) with
foreign keys enforced, a busy timeout and ``synchronous=FULL`` for the transactions that
acknowledge something to a participant (:func:`begin_durable`): their COMMIT waits until
the write-ahead log is on the disk, so a submission the participant was told is saved
survives a power cut or an operating-system crash (under NORMAL the last commits before
one may roll back). Every SQLite transaction begins with
``BEGIN IMMEDIATE`` (except on :func:`reading` engines): it takes the write lock at once,
so two processes that read and then write (an assignment, a submission, an event appended
to the hash chain) queue on the busy timeout instead of failing with "database is locked"
when a read lock cannot be upgraded.
``TEACHLAB_DATABASE_URL=postgresql+psycopg://...`` runs the same code on PostgreSQL, where
the services serialise those writes with an advisory lock (:func:`lock_for_update`).
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import AsyncIterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any

from fastapi import Depends, Request
from sqlalchemy import DateTime, Dialect, Engine, MetaData, create_engine, event, func, select
from sqlalchemy.engine import make_url
from sqlalchemy.orm import DeclarativeBase, Session
from sqlalchemy.types import TypeDecorator

SQLITE_BUSY_TIMEOUT_SECONDS = 30.0
SQLITE_POOL_SIZE = 40
SQLITE_SYNCHRONOUS_MODES = ("FULL", "NORMAL")
# A PostgreSQL server that does not answer (a dropped packet, a host gone) fails a request
# after this long instead of leaving it hanging; a refused connection fails at once.
POSTGRES_CONNECT_TIMEOUT_SECONDS = 5
# How long a request waits for a free pooled connection before it is answered 503.
POSTGRES_POOL_TIMEOUT_SECONDS = 10.0

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

MIGRATIONS_DIR = Path(__file__).resolve().parent.parent / "migrations"


class UTCDateTime(TypeDecorator[datetime]):
    """A timezone-aware UTC timestamp on every backend.

    SQLite has no time zones: values are stored as naive UTC and given back as aware UTC,
    so the application only ever sees aware datetimes. A naive value is refused rather
    than guessed at.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: timestamps must be timezone-aware")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {datetime: UTCDateTime()}  # noqa: RUF012 (SQLAlchemy reads it)


def _configure_sqlite(engine: Engine, busy_timeout_seconds: float, synchronous: str) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: sqlite3.Connection, record: Any) -> None:
        # Hand transaction control to SQLAlchemy (pysqlite would BEGIN lazily and deferred).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={int(busy_timeout_seconds * 1000)}")
        # A per-connection setting: every pooled connection starts with the durable one,
        # and each writing transaction below sets its own before it begins.
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.close()
        record.info[_SYNCHRONOUS] = synchronous

    # One writing transaction at a time within this process. Threads that want the write
    # lock queue here and the next one wakes the moment it is free; without this they
    # would all poll SQLite's busy handler, whose sleeps grow to 100 ms a try, and under
    # many simultaneous requests a few would starve for seconds. Other processes still
    # wait on the busy timeout. The lock is let go when the connection returns to the
    # pool, after its COMMIT or ROLLBACK has run.
    writer = threading.Lock()

    # The commits that acknowledge nothing to a participant (an event, the sliders, a score
    # check, a renewed last_seen_at) skip the fsync; see begin_durable for why that is safe.
    routine = "NORMAL"

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        options = connection.get_execution_options()
        mode = options.get(_SQLITE_BEGIN_OPTION, "IMMEDIATE")
        if mode == "IMMEDIATE":
            if not connection.info.get(_HOLDS_WRITER):
                if not writer.acquire(timeout=busy_timeout_seconds):
                    raise sqlite3.OperationalError("database is locked")
                connection.info[_HOLDS_WRITER] = True
            wanted = synchronous if options.get(_DURABLE_OPTION) else routine
            if connection.info.get(_SYNCHRONOUS) != wanted:
                # Outside a transaction, where SQLite lets the setting change.
                _execute_on_driver(connection, f"PRAGMA synchronous={wanted}")
                connection.info[_SYNCHRONOUS] = wanted
        _execute_on_driver(connection, f"BEGIN {mode}")

    @event.listens_for(engine, "checkin")
    def _on_checkin(_dbapi_connection: Any, record: Any) -> None:
        if record.info.pop(_HOLDS_WRITER, False):
            writer.release()


def _execute_on_driver(connection: Any, statement: str) -> None:
    """Run ``statement`` on the sqlite3 connection itself, past SQLAlchemy's execution
    machinery: every transaction begins with one (and the writes run with the write lock
    held), and going through ``exec_driver_sql`` cost more than SQLite takes to run it."""
    connection.connection.driver_connection.execute(statement)


_SQLITE_BEGIN_OPTION = "teachlab_sqlite_begin"
_DURABLE_OPTION = "teachlab_durable"
_HOLDS_WRITER = "teachlab_holds_writer"
_SYNCHRONOUS = "teachlab_synchronous"
_READING = {_SQLITE_BEGIN_OPTION: "DEFERRED"}
_DURABLE = {_DURABLE_OPTION: True}


def reading(engine: Engine) -> Engine:
    """``engine`` for work that only reads (an export, a dashboard, a check).

    On SQLite its transactions begin DEFERRED: they read a snapshot and never hold the
    write lock, so a long export does not make participants wait.
    """
    return engine.execution_options(**_READING)


def begin_reading(session: Session) -> None:
    """Begin ``session``'s transaction as one that only reads (SQLite: DEFERRED).

    Call it before the transaction's first statement. Readers run side by side instead of
    queueing on the write lock; the transaction must not write, and a request that writes
    afterwards commits this one first and writes in a transaction of its own.
    """
    if session.in_transaction():
        raise RuntimeError("begin_reading must start the transaction, not join one")
    session.connection(execution_options=_READING)


def begin_durable(session: Session) -> None:
    """Begin ``session``'s transaction as one that acknowledges something to a participant.

    Call it before the transaction's first statement, in the enrolment, the submission
    and the questionnaire submission: on SQLite with ``synchronous=FULL`` (the server's
    setting) its COMMIT returns only once the write-ahead log is on the disk, so what the
    participant is told is saved survives a power cut or an operating-system crash.

    The other writing transactions (events, the sliders, score checks) commit under
    NORMAL, without an fsync of their own. That keeps the promise: the log is one file
    written in commit order and SQLite recovers it up to its first incomplete frame, so a
    crash can only take the newest routine commits, never one before a durable commit
    (whose fsync took everything written before it), and the event hash chain stays a
    whole prefix. On PostgreSQL every commit is durable anyway.
    """
    if session.in_transaction():
        raise RuntimeError("begin_durable must start the transaction, not join one")
    session.connection(execution_options=_DURABLE)


def create_db_engine(
    url: str,
    *,
    busy_timeout_seconds: float = SQLITE_BUSY_TIMEOUT_SECONDS,
    synchronous: str = "FULL",
) -> Engine:
    """An engine for ``url``.

    SQLite files get WAL, foreign keys, ``busy_timeout_seconds``, ``synchronous`` (FULL
    unless a benchmark asks for NORMAL) and BEGIN IMMEDIATE; PostgreSQL gets a connect
    and a pool timeout, so that a database that went away fails requests quickly.
    """
    if synchronous not in SQLITE_SYNCHRONOUS_MODES:
        raise ValueError(
            f"synchronous must be one of {SQLITE_SYNCHRONOUS_MODES}, not {synchronous!r}"
        )
    if url.startswith("sqlite"):
        in_memory = make_url(url).database in (None, "", ":memory:")
        # A file gets a connection per request thread (the server's threadpool has 40),
        # so requests queue on the write lock and never time out waiting for a connection.
        pool = {} if in_memory else {"pool_size": SQLITE_POOL_SIZE, "max_overflow": 0}
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "timeout": busy_timeout_seconds},
            **pool,
        )
        _configure_sqlite(engine, busy_timeout_seconds, synchronous)
        return engine
    connect_args = (
        {"connect_timeout": POSTGRES_CONNECT_TIMEOUT_SECONDS}
        if url.startswith("postgresql")
        else {}
    )
    return create_engine(
        url,
        pool_pre_ping=True,
        pool_timeout=POSTGRES_POOL_TIMEOUT_SECONDS,
        connect_args=connect_args,
    )


def lock_for_update(session: Session, key: int) -> None:
    """Serialise the rest of this transaction with every other one that takes ``key``.

    On SQLite the transaction already holds the database's write lock (BEGIN IMMEDIATE);
    on PostgreSQL a transaction-scoped advisory lock does the same for this one resource
    (the group assignment, the event chain), across processes.
    """
    if session.get_bind().dialect.name == "postgresql":
        session.execute(select(func.pg_advisory_xact_lock(key)))


def migrate_to_head(url: str) -> None:
    """Apply every Alembic migration to the database at ``url``."""
    from alembic import command
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    command.upgrade(config, "head")


# The two dependencies below are async because they do no I/O (a Session connects at its
# first statement): FastAPI would run a plain ``def`` one in its threadpool, and every such
# hop costs a request a wait for a free thread and for the GIL once the server is busy.


async def get_engine(request: Request) -> Engine:
    return request.app.state.engine


async def get_session(request: Request) -> AsyncIterator[Session]:
    """One session per request on the app's engine; whatever the route did not commit is
    rolled back.

    It reads the engine itself rather than through :func:`get_engine`: every request has
    a session, and each dependency costs it a step of FastAPI's dependency solving.

    Routes end their transactions themselves, so closing the session here, on the event
    loop, only returns an already released connection (or rolls back a failed request).
    """
    with Session(request.app.state.engine, expire_on_commit=False) as session:
        yield session


# Closed as soon as the route function returns, before the response is sent: a transaction
# a route left open (on SQLite, holding the write lock) never waits on the client.
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
