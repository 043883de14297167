"""``teachlab backup``: a consistent copy of a live SQLite database, and clear refusals."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session
from study_client import Enrolled

from app.cli import main
from app.db import create_db_engine, utcnow
from app.models import Event
from app.services.events import append_event
from app.services.integrity import IntegrityError, backup_sqlite, verify_database

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

SUBMISSIONS = 2 * 6


@pytest.fixture
def database_url(tmp_path: Path) -> Iterator[str]:
    """SQLite only: the online backup API is SQLite's (PostgreSQL has pg_dump)."""
    yield f"sqlite:///{tmp_path / 'study.db'}"


def _event_hashes(engine: Engine) -> list[str]:
    with Session(engine) as session:
        return list(session.scalars(select(Event.hash).order_by(Event.id)))


def test_a_backup_taken_while_the_log_grows_is_a_whole_prefix(
    finished_study: list[Enrolled], engine: Engine, database_url: str, tmp_path: Path
) -> None:
    participant_id = finished_study[0].participant_id
    stop = threading.Event()
    appended = 0

    def keep_writing() -> None:
        nonlocal appended
        writer = create_db_engine(database_url)
        while not stop.is_set():
            with Session(writer) as session:
                append_event(
                    session,
                    participant_id=participant_id,
                    kind="focus",
                    phase=None,
                    payload={"n": appended},
                    created_at=utcnow(),
                )
                session.commit()
            appended += 1
        writer.dispose()

    writer_thread = threading.Thread(target=keep_writing)
    writer_thread.start()
    copies = []
    try:
        for index in range(5):
            copies.append(backup_sqlite(database_url, tmp_path / f"copy-{index}.db").copy)
    finally:
        stop.set()
        writer_thread.join()

    source_hashes = _event_hashes(engine)
    assert appended > 0
    for copy in copies:
        copy_engine = create_db_engine(f"sqlite:///{copy}")
        report = verify_database(copy_engine)
        copied = _event_hashes(copy_engine)
        copy_engine.dispose()
        assert report.intact, report.findings
        assert report.submissions == SUBMISSIONS
        # One snapshot: the log as it stood at one moment, never a torn mix.
        assert copied == source_hashes[: len(copied)]


def test_backup_command_writes_a_copy_that_verifies(
    finished_study: list[Enrolled],
    database_url: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "backup.db"

    assert main(["backup", "--db", database_url, "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    assert main(["verify", "--db", f"sqlite:///{out}"]) == 0
    assert f"{SUBMISSIONS} submissions recomputed" in capsys.readouterr().out
    assert not (tmp_path / ".backup.db.partial").exists()


def test_backup_refuses_to_overwrite_the_database(
    finished_study: list[Enrolled], database_url: str, tmp_path: Path
) -> None:
    with pytest.raises(IntegrityError, match="overwrite the database"):
        backup_sqlite(database_url, tmp_path / "study.db")


def test_backup_refuses_postgresql_and_missing_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    postgres = "postgresql+psycopg://someone:secret@db.example/study"
    assert main(["backup", "--db", postgres, "--out", str(tmp_path / "x.db")]) == 1
    error = capsys.readouterr().err
    assert "is not a SQLite database" in error and "secret" not in error
    assert error.count("\n") == 1

    missing = tmp_path / "nowhere.db"
    assert main(["backup", "--db", f"sqlite:///{missing}", "--out", str(tmp_path / "x.db")]) == 1
    assert f"there is no database at {missing}" in capsys.readouterr().err
    assert not missing.exists() and not (tmp_path / "x.db").exists()


def test_verify_does_not_create_a_missing_database(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nowhere.db"
    assert main(["verify", "--db", f"sqlite:///{missing}"]) == 1
    assert "there is no database" in capsys.readouterr().err
    assert not missing.exists()


def test_verify_reports_a_file_that_is_not_a_study_database(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty.db"
    create_db_engine(f"sqlite:///{empty}").connect().close()
    assert main(["verify", "--db", f"sqlite:///{empty}"]) == 1
    error = capsys.readouterr().err
    assert "cannot read the study database" in error and error.count("\n") == 1


def test_an_in_memory_database_has_no_file_to_copy(tmp_path: Path) -> None:
    with pytest.raises(IntegrityError, match="in-memory"):
        backup_sqlite("sqlite://", tmp_path / "x.db")
