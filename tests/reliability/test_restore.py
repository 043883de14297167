"""``teachlab restore``: the drill (back up under load, restore on a fresh server) and the
checks that refuse a backup that is not whole or a database that is still in use."""

from __future__ import annotations

import asyncio
import hashlib
import secrets
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, text
from study_client import Enrolled

from app.bots.live_server import LiveServer
from app.bots.scripted import RequestLog, ScriptedParticipant
from app.cli import main
from app.config import Settings
from app.db import MIGRATIONS_DIR
from app.main import create_app
from app.services.integrity import backup_sqlite

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

PARTICIPANTS = 3
PHASES = 6
BACKUP_AFTER_SUBMISSIONS = PARTICIPANTS * PHASES // 3


@pytest.fixture
def database_url(tmp_path: Path) -> Iterator[str]:
    """SQLite only: restore is SQLite's (PostgreSQL has pg_restore)."""
    yield f"sqlite:///{tmp_path / 'study.db'}"


async def _run_with_a_backup(server: LiveServer, backup: Path) -> set[tuple[str, int]]:
    """Run the participants, back up mid-run; (participant, phase) acknowledged before it."""
    log = RequestLog()
    async with httpx.AsyncClient(base_url=server.base_url, timeout=60.0) as client:
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(3).spawn(PARTICIPANTS)]
        participants = [
            ScriptedParticipant(client, log, f"drill-{k}", rng) for k, rng in enumerate(rngs)
        ]
        runs = [asyncio.create_task(p.run()) for p in participants]
        records = [p.record for p in participants]
        while sum(len(r.acknowledged) for r in records) < BACKUP_AFTER_SUBMISSIONS:
            if all(run.done() for run in runs):
                break
            await asyncio.sleep(0.01)
        acknowledged = {(r.external_id, phase) for r in records for phase in r.acknowledged}
        database_url = server.env["TEACHLAB_DATABASE_URL"]
        # While the participants go on submitting.
        status = await asyncio.to_thread(
            main, ["backup", "--db", database_url, "--out", str(backup)]
        )
        assert status == 0
        await asyncio.gather(*runs)
    assert not log.errors, log.errors[:3]
    return acknowledged


def _exported(client: TestClient, admin_token: str) -> set[tuple[str, int]]:
    headers = {"Authorization": f"Bearer {admin_token}"}
    people = client.get("/api/admin/export/participants.json", headers=headers)
    submissions = client.get("/api/admin/export/submissions.json", headers=headers)
    assert people.status_code == submissions.status_code == 200
    external = {row["participant_id"]: row["external_id"] for row in people.json()}
    return {(external[row["participant_id"]], row["phase"]) for row in submissions.json()}


@pytest.mark.slow
@pytest.mark.process
def test_the_restore_drill_brings_back_every_acknowledged_submission(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    admin_token = secrets.token_urlsafe(32)
    (tmp_path / "live").mkdir()
    (tmp_path / "fresh").mkdir()
    backup = tmp_path / "backup.db"
    live_url = f"sqlite:///{tmp_path / 'live' / 'study.db'}"
    with LiveServer(live_url, tmp_path / "live", env={"TEACHLAB_ADMIN_TOKEN": admin_token}) as live:
        acknowledged = asyncio.run(_run_with_a_backup(live, backup))
    assert 0 < len(acknowledged) < PARTICIPANTS * PHASES  # the backup came mid-run

    fresh_url = f"sqlite:///{tmp_path / 'fresh' / 'study.db'}"
    assert main(["restore", "--from", str(backup), "--db", fresh_url]) == 0
    assert "restored" in capsys.readouterr().out
    # The fresh server, in this process (its start is what teachlab serve does, less uvicorn).
    restored = create_app(Settings(database_url=fresh_url, admin_token=admin_token))
    try:
        with TestClient(restored) as client:
            exported = _exported(client, admin_token)
            # A server has it open: replacing it under the server would lose what it writes.
            assert main(["restore", "--from", str(backup), "--db", fresh_url]) == 1
            error = capsys.readouterr().err
            assert "open in another process" in error and "unchanged" in error
    finally:
        restored.state.engine.dispose()
    assert acknowledged <= exported
    assert main(["verify", "--db", fresh_url]) == 0
    assert "intact" in capsys.readouterr().out


def _stamped_backup(database_url: str, backup: Path) -> Path:
    """A backup of the fixture's study (made from the models) marked at the schema head."""
    from alembic import command
    from alembic.config import Config

    backup_sqlite(database_url, backup)
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", f"sqlite:///{backup}")
    command.stamp(config, "head")
    return backup


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_backup_with_a_broken_event_chain_is_refused(
    finished_study: list[Enrolled],
    engine: Engine,
    database_url: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    backup = _stamped_backup(database_url, tmp_path / "backup.db")
    with sqlite3.connect(backup) as tampered:
        tampered.execute("UPDATE event SET phase = 5 WHERE id = 3")
    live = tmp_path / "other.db"
    backup_sqlite(database_url, live)
    engine.dispose()
    before = _digest(live)

    assert main(["restore", "--from", str(backup), "--db", f"sqlite:///{live}"]) == 1
    error = capsys.readouterr().err
    assert "fails teachlab verify" in error and "event 3" in error
    assert _digest(live) == before
    assert sorted(p.name for p in tmp_path.iterdir() if "other" in p.name) == ["other.db"]


def test_a_file_that_is_not_a_study_database_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    not_a_database = tmp_path / "notes.db"
    not_a_database.write_text("not a database at all\n" * 100)
    target = f"sqlite:///{tmp_path / 'study.db'}"
    assert main(["restore", "--from", str(not_a_database), "--db", target]) == 1
    assert "not a readable SQLite database" in capsys.readouterr().err
    assert not (tmp_path / "study.db").exists()

    empty = tmp_path / "empty.db"
    sqlite3.connect(empty).close()
    assert main(["restore", "--from", str(empty), "--db", target]) == 1
    assert "not a teachlab database" in capsys.readouterr().err


def test_restore_keeps_the_database_it_replaces(
    finished_study: list[Enrolled],
    engine: Engine,
    database_url: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    backup = _stamped_backup(database_url, tmp_path / "backup.db")
    with engine.begin() as connection:
        connection.execute(text("DELETE FROM draft"))
    engine.dispose()
    before = _digest(tmp_path / "study.db")

    assert main(["restore", "--from", str(backup), "--db", database_url]) == 0
    (kept,) = tmp_path.glob("study.db.before-restore-*")
    assert str(kept) in capsys.readouterr().out
    assert _digest(kept) == before
    assert main(["verify", "--db", database_url]) == 0
