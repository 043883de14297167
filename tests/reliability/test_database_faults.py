"""SQLite faults: durable commits, a file locked by another process, a full disk.

Each fault must answer every request 503 with ``Retry-After`` and a JSON detail within a
bounded time (never a 500 or a hang), make ``/healthz`` 503, be logged once when it starts
and once when it ends, store nothing half, and leave a server that goes on as before.
"""

from __future__ import annotations

import logging
import secrets
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from questionnaire_study import ANSWERS, write_study
from sqlalchemy import Engine, event, func, select
from sqlalchemy.orm import Session
from study_client import BASE_URL, ORDINARY

from app.config import Settings
from app.db import Base, create_db_engine
from app.main import create_app
from app.models import Event, Participant, Submission
from app.rate_limit import ENROLMENT_REPEATS_PER_MINUTE
from app.services.integrity import verify_database
from app.teaching import evaluate_demonstration, get_skill

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

BUSY_TIMEOUT_SECONDS = 0.3
# What "bounded" means here: the busy timeout and some, far from a hung request.
ANSWER_WITHIN_SECONDS = 5.0
SQLITE_FULL_SYNCHRONOUS = 2  # PRAGMA synchronous's answer for FULL
FAULT_LOGGER = "app.services.health"


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    engine = create_db_engine(url)
    Base.metadata.create_all(engine)
    engine.dispose()
    return url


@pytest.fixture
def server(sqlite_url: str) -> Iterator[TestClient]:
    """The app on its own engine (as ``teachlab serve`` builds it), with a short busy timeout."""
    settings = Settings(
        database_url=sqlite_url,
        admin_token="test-admin-token-0123456789abcdef",
        sqlite_busy_timeout_seconds=BUSY_TIMEOUT_SECONDS,
        # The full disk is filled with events, more than a participant may send a minute.
        events_per_minute=100_000,
    )
    application = create_app(settings)
    with TestClient(application, base_url=BASE_URL) as client:
        yield client
    application.state.engine.dispose()


def _enrol(client: TestClient) -> dict[str, str]:
    response = client.post("/api/participants", json={"consent": True, "external_id": None})
    assert response.status_code == 201, response.text
    return {"Authorization": f"Bearer {response.json()['token']}"}


def _assert_unavailable(response: Any, mentions: str) -> None:
    assert response.status_code == 503, response.text
    assert int(response.headers["Retry-After"]) > 0
    assert mentions in response.json()["detail"]
    assert "Nothing of this request was saved" in response.json()["detail"]


def _fault_lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == FAULT_LOGGER]


# --- power loss -------------------------------------------------------------------------


# The tables whose new rows a participant is told are saved: the enrolment, a submission,
# a questionnaire's answers.
ACKNOWLEDGED_TABLES = ("participant", "submission", "questionnaire_response")
SQLITE_NORMAL_SYNCHRONOUS = 1


def _synchronous_at_each_commit(engine: Engine) -> list[tuple[set[str], int]]:
    """Record, at every COMMIT on ``engine``: the tables its transaction inserted into and
    the connection's ``PRAGMA synchronous`` (asked of SQLite itself, at that moment)."""
    commits: list[tuple[set[str], int]] = []

    @event.listens_for(engine, "begin")
    def _begun(connection: Any) -> None:
        connection.info["inserted"] = set()

    @event.listens_for(engine, "before_cursor_execute")
    def _statement(connection: Any, _c: Any, statement: str, *_args: Any) -> None:
        if statement.startswith("INSERT INTO "):
            connection.info["inserted"].add(statement.split()[2])

    @event.listens_for(engine, "commit")
    def _commit(connection: Any) -> None:
        raw = connection.connection.driver_connection
        mode = raw.execute("PRAGMA synchronous").fetchone()[0]
        commits.append((connection.info.pop("inserted", set()), mode))

    return commits


def test_what_a_participant_is_told_is_saved_commits_durably(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    setup = create_db_engine(url)
    Base.metadata.create_all(setup)
    setup.dispose()
    settings = Settings(
        database_url=url,
        admin_token="test-admin-token-0123456789abcdef",
        study_file=write_study(tmp_path),
    )
    application = create_app(settings)
    commits = _synchronous_at_each_commit(application.state.engine)
    with TestClient(application, base_url=BASE_URL) as client:
        headers = _enrol(client)
        me = "/api/participants/me"
        assert client.post(
            f"{me}/questionnaires/about", json={"answers": ANSWERS["about"]}, headers=headers
        ).is_success
        page_view = {"kind": "page_view", "phase": None, "detail": None}
        assert client.post(f"{me}/events", json=page_view, headers=headers).is_success
        body = {"phase": 1, "points": ORDINARY}
        assert client.put(f"{me}/draft", json=body, headers=headers).is_success
        assert client.post(f"{me}/demonstrations", json=body, headers=headers).is_success
    application.state.engine.dispose()

    acknowledged = [
        (tables, mode) for tables, mode in commits if tables & set(ACKNOWLEDGED_TABLES)
    ]
    assert {table for tables, _ in acknowledged for table in tables} >= set(ACKNOWLEDGED_TABLES)
    assert [mode for _, mode in acknowledged] == [SQLITE_FULL_SYNCHRONOUS] * 3
    # The commits that acknowledge nothing (the event, the sliders) skip the fsync.
    routine = [mode for tables, mode in commits if tables and not tables & set(ACKNOWLEDGED_TABLES)]
    assert routine and set(routine) == {SQLITE_NORMAL_SYNCHRONOUS}


def test_normal_synchronous_is_only_there_when_asked_for(sqlite_url: str) -> None:
    engine = create_db_engine(sqlite_url, synchronous="NORMAL")
    try:
        with engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA synchronous").scalar() == 1
    finally:
        engine.dispose()
    with pytest.raises(ValueError, match="synchronous must be one of"):
        create_db_engine(sqlite_url, synchronous="OFF")


# --- a file locked by another process ---------------------------------------------------

_HOLD_THE_LOCK = """
import sqlite3, sys
connection = sqlite3.connect(sys.argv[1], isolation_level=None)
connection.execute("BEGIN IMMEDIATE")
print("locked", flush=True)
sys.stdin.read()
connection.execute("ROLLBACK")
"""


@pytest.fixture
def lock_holder(sqlite_url: str) -> Iterator[Callable[[], subprocess.Popen[str]]]:
    """Starts a process that holds the write lock until its stdin is closed."""
    holders: list[subprocess.Popen[str]] = []

    def hold() -> subprocess.Popen[str]:
        holder = subprocess.Popen(
            [sys.executable, "-c", _HOLD_THE_LOCK, sqlite_url.removeprefix("sqlite:///")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        holders.append(holder)
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        return holder

    yield hold
    for holder in holders:
        if holder.poll() is None:
            holder.kill()
            holder.wait()


@pytest.mark.process
def test_a_file_locked_by_another_process_answers_503_then_recovers(
    server: TestClient,
    lock_holder: Callable[[], subprocess.Popen[str]],
    sqlite_url: str,
    caplog: pytest.LogCaptureFixture,
) -> None:
    headers = _enrol(server)
    body = {"phase": 1, "points": ORDINARY}
    assert server.put("/api/participants/me/draft", json=body, headers=headers).status_code == 204
    # Compile the learner's kernels now, so that the timing below is the database's alone.
    evaluate_demonstration(get_skill("S1"), [(p["q"], p["qd"]) for p in ORDINARY], eps=[0, 0])
    caplog.set_level(logging.INFO, logger=FAULT_LOGGER)
    holder = lock_holder()

    for _ in range(3):
        started = time.monotonic()
        _assert_unavailable(
            server.post("/api/participants/me/demonstrations", json=body, headers=headers),
            "locked by another program",
        )
        assert time.monotonic() - started < ANSWER_WITHIN_SECONDS
        _assert_unavailable(
            server.put("/api/participants/me/draft", json=body, headers=headers), "locked"
        )
    health = server.get("/healthz")
    assert health.status_code == 503 and "locked" in health.json()["detail"]
    assert int(health.headers["Retry-After"]) > 0
    # Reads go on while the lock is held: the participant's state and sliders are there.
    state = server.get("/api/participants/me", headers=headers)
    assert state.status_code == 200 and state.json()["draft"] == ORDINARY
    assert server.get("/healthz").status_code == 503  # a read does not end a write fault

    (started_line,) = _fault_lines(caplog)
    assert "locked by another program" in started_line and "503" in started_line

    holder.communicate("", timeout=10)
    submitted = server.post("/api/participants/me/demonstrations", json=body, headers=headers)
    assert submitted.status_code == 201, submitted.text
    assert server.get("/healthz").status_code == 200
    lines = _fault_lines(caplog)
    assert len(lines) == 2 and "works again" in lines[1]

    engine = create_db_engine(sqlite_url)
    try:
        with Session(engine) as session:
            assert session.scalar(select(func.count()).select_from(Submission)) == 1
        assert verify_database(engine).intact
    finally:
        engine.dispose()


@pytest.mark.process
def test_a_consent_retried_through_an_outage_enrols_once_the_database_is_back(
    server: TestClient, lock_holder: Callable[[], subprocess.Popen[str]], sqlite_url: str
) -> None:
    """The consent page sends its consent again after each 503, with the same key, for as
    long as the outage lasts: none of those tries stored anything, so none is a repeat of an
    admitted consent, and the participant is not refused as replaying it."""
    key = secrets.token_urlsafe(16)
    consent = {"consent": True, "external_id": None, "enrolment_key": key}
    holder = lock_holder()
    for _ in range(ENROLMENT_REPEATS_PER_MINUTE + 2):
        _assert_unavailable(server.post("/api/participants", json=consent), "locked")
    holder.communicate("", timeout=10)

    enrolled = server.post("/api/participants", json=consent)
    assert enrolled.status_code == 201, enrolled.text
    server.cookies.clear()  # its answer lost: the same consent once more
    again = server.post("/api/participants", json=consent)
    assert again.status_code == 200, again.text
    engine = create_db_engine(sqlite_url)
    try:
        with Session(engine) as session:
            assert session.scalar(select(func.count()).select_from(Participant)) == 1
    finally:
        engine.dispose()
    me = server.get(
        "/api/participants/me", headers={"Authorization": f"Bearer {again.json()['token']}"}
    )
    assert me.status_code == 200 and me.json()["phase"] == 1


@pytest.mark.process
def test_the_dashboard_reads_while_the_write_lock_is_held(
    server: TestClient, lock_holder: Callable[[], subprocess.Popen[str]]
) -> None:
    """Its polls never take the write lock: a burst of submissions does not stall them,
    and they never hold up a participant's write."""
    headers = _enrol(server)
    body = {"phase": 1, "points": ORDINARY}
    assert server.post("/api/participants/me/demonstrations", json=body, headers=headers).is_success
    admin = {"Authorization": "Bearer test-admin-token-0123456789abcdef"}
    holder = lock_holder()
    try:
        for path in ("/api/admin/progress", "/api/admin/results"):
            # A read that queued for the lock would be answered 503 after the busy timeout.
            response = server.get(path, headers=admin)
            assert response.status_code == 200, f"{path}: {response.text}"
        (phase_1,) = (p for p in response.json()["phases"] if p["phase"] == 1)
        assert sum(cell["n"] for cells in phase_1["measures"].values() for cell in cells) >= 1
    finally:
        holder.communicate("", timeout=10)


# --- a full disk ------------------------------------------------------------------------


class DiskCap:
    """``PRAGMA max_page_count`` on every connection the app checks out: a disk that is full
    at the database's present size (``fill``), or roomy again (``clear``)."""

    UNLIMITED = 1_073_741_823

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.pages: int | None = None
        event.listen(engine, "checkout", self._apply)

    def _apply(self, dbapi_connection: Any, _record: Any, _proxy: Any) -> None:
        cursor = dbapi_connection.cursor()
        cursor.execute(f"PRAGMA max_page_count = {self.pages or self.UNLIMITED}")
        cursor.close()

    def fill(self) -> None:
        with self.engine.connect() as connection:
            self.pages = int(connection.exec_driver_sql("PRAGMA page_count").scalar() or 0)

    def clear(self) -> None:
        self.pages = None


def _counts(engine: Engine) -> tuple[int, int]:
    with Session(engine) as session:
        submissions = session.scalar(select(func.count()).select_from(Submission)) or 0
        events = session.scalar(select(func.count()).select_from(Event)) or 0
    return submissions, events


def test_a_full_disk_answers_503_stores_nothing_half_and_resumes(
    server: TestClient, sqlite_url: str, caplog: pytest.LogCaptureFixture
) -> None:
    headers = _enrol(server)
    engine: Engine = server.app.state.engine  # type: ignore[attr-defined]
    cap = DiskCap(engine)
    cap.fill()

    # Events of shrinking size until not even the smallest fits: the last free bytes of
    # every page the event log uses are gone. Each is stored whole or refused, never torn.
    acknowledged = 0
    for pad in (2000, 400, 50, 0):
        for _ in range(500):
            sent = server.post(
                "/api/participants/me/events",
                json={"kind": "slider_move", "phase": 1, "detail": {"pad": "x" * pad}},
                headers=headers,
            )
            if sent.status_code == 503:
                _assert_unavailable(sent, "disk is full")
                break
            assert sent.status_code == 204, sent.text
            acknowledged += 1
        else:
            pytest.fail("500 events fitted in a database capped at its size")
    before = _counts(engine)
    assert before[1] == acknowledged + 1  # and the consent
    caplog.set_level(logging.INFO, logger=FAULT_LOGGER)
    caplog.clear()  # the filling above met the edge of the disk more than once

    body = {"phase": 1, "points": ORDINARY}
    for _ in range(3):
        _assert_unavailable(
            server.post("/api/participants/me/demonstrations", json=body, headers=headers),
            "disk is full",
        )
    health = server.get("/healthz")
    assert health.status_code == 503 and "disk is full" in health.json()["detail"]
    # Nothing of the refused submission is there, neither the row nor its event.
    assert _counts(engine) == before
    assert before[0] == 0
    checked = create_db_engine(sqlite_url)
    try:
        report = verify_database(checked)
        assert report.intact, report.findings
    finally:
        checked.dispose()
    assert _fault_lines(caplog) == []  # the fault was logged when it began, not again

    cap.clear()
    submitted = server.post("/api/participants/me/demonstrations", json=body, headers=headers)
    assert submitted.status_code == 201, submitted.text
    assert server.get("/healthz").status_code == 200
    assert _counts(engine)[0] == 1
    (over,) = _fault_lines(caplog)
    assert "works again" in over
    checked = create_db_engine(sqlite_url)
    try:
        assert verify_database(checked).intact
    finally:
        checked.dispose()
