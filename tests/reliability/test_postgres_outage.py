"""PostgreSQL stopped in the middle of a run, then started again: 503s, then nothing lost.

The test runs its own throw-away PostgreSQL cluster (on a port of its own, so that
stopping it leaves the suite's server alone) wherever the suite runs on PostgreSQL, i.e.
when scripts/test found PostgreSQL's programs and set ``TEACHLAB_TEST_POSTGRES_URL``. The
participants are scripted clients that resend a request the server answered 503, after
its ``Retry-After``, as the participant's page does.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import secrets
import shutil
import subprocess
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, select, text
from sqlalchemy.orm import Session

from app.bots.live_server import LiveServer, free_port
from app.bots.scripted import ParticipantRecord, RequestLog, ScriptedParticipant
from app.db import create_db_engine
from app.models import Event, Participant, Submission
from app.services.integrity import verify_database

pytestmark = [
    pytest.mark.skipif(
        os.environ.get("TEACHLAB_TEST_POSTGRES_URL") is None,
        reason="the suite runs on SQLite only here (scripts/test found no PostgreSQL)",
    ),
    pytest.mark.process,
]

PARTICIPANTS = 4
PHASES = 6
STOP_AFTER_SUBMISSIONS = PARTICIPANTS * PHASES // 3
ORDINARY = [{"q": 1.2, "qd": -0.5}, {"q": -0.3, "qd": 2.5}]
RETRY_SECONDS = 120.0
# A request to a server whose database is gone must be answered within this [s].
ANSWER_WITHIN_SECONDS = 10.0


def _postgres_programs() -> Path:
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
    if not found:
        pytest.fail("TEACHLAB_TEST_POSTGRES_URL is set but no initdb under /usr/lib/postgresql")
    return found[-1].parent


class ThrowAwayPostgres:
    """A PostgreSQL cluster in a temporary folder on loopback, as scripts/test-postgres.sh
    starts one (as the postgres user when run as root, since initdb refuses root)."""

    def __init__(self) -> None:
        self.programs = _postgres_programs()
        self.folder = Path(tempfile.mkdtemp(prefix="teachlab-pg-outage-"))
        self.port = free_port()
        self.as_root = os.geteuid() == 0
        if self.as_root:
            shutil.chown(self.folder, "postgres")
        self._run(f"'{self.programs}/initdb' -D '{self.folder}/data' -U teachlab --auth=trust")

    def _run(self, command: str) -> None:
        argv = (
            ["su", "postgres", "-s", "/bin/sh", "-c", command]
            if self.as_root
            else [
                "sh",
                "-c",
                command,
            ]
        )
        subprocess.run(argv, check=True, capture_output=True, timeout=120)

    def start(self) -> None:
        options = f"-c listen_addresses=127.0.0.1 -p {self.port} -k '{self.folder}' -c fsync=off"
        self._run(
            f"'{self.programs}/pg_ctl' -D '{self.folder}/data' -l '{self.folder}/log' -w "
            f'-o "{options}" start'
        )

    def stop(self) -> None:
        """As a crash would: no shutdown checkpoint, every connection cut."""
        self._run(f"'{self.programs}/pg_ctl' -D '{self.folder}/data' -m immediate -w stop")

    def url(self, database: str) -> str:
        return f"postgresql+psycopg://teachlab@127.0.0.1:{self.port}/{database}"

    def remove(self) -> None:
        with contextlib.suppress(subprocess.CalledProcessError):
            self.stop()
        shutil.rmtree(self.folder, ignore_errors=True)


@pytest.fixture
def postgres() -> Iterator[ThrowAwayPostgres]:
    cluster = ThrowAwayPostgres()
    cluster.start()
    try:
        server = create_engine(cluster.url("postgres"), isolation_level="AUTOCOMMIT")
        with server.connect() as connection:
            connection.execute(text("CREATE DATABASE study"))
        server.dispose()
        yield cluster
    finally:
        cluster.remove()


def _probe_while_down(server: LiveServer, token: str) -> list[tuple[int, str, float]]:
    """(status, Retry-After, seconds) of the participant's requests and /healthz."""
    headers = {"Authorization": f"Bearer {token}"}
    requests = [
        ("GET", "/api/participants/me", None),
        ("PUT", "/api/participants/me/draft", {"phase": 1, "points": ORDINARY}),
        ("POST", "/api/participants", {"consent": True, "external_id": None}),
        ("GET", "/healthz", None),
    ]
    answers = []
    with httpx.Client(base_url=server.base_url, timeout=60.0) as client:
        for method, path, body in requests:
            started = time.monotonic()
            response = client.request(method, path, json=body, headers=headers)
            elapsed = time.monotonic() - started
            assert isinstance(response.json()["detail"], str)
            answers.append((response.status_code, response.headers.get("Retry-After", ""), elapsed))
    return answers


async def _run_with_an_outage(
    server: LiveServer, postgres: ThrowAwayPostgres
) -> tuple[list[ParticipantRecord], set[tuple[str, int]], RequestLog, list[tuple[int, str, float]]]:
    log = RequestLog()
    async with httpx.AsyncClient(base_url=server.base_url, timeout=60.0) as client:
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(12).spawn(PARTICIPANTS)]
        participants = [
            ScriptedParticipant(client, log, f"outage-{k}", rng, retry_seconds=RETRY_SECONDS)
            for k, rng in enumerate(rngs)
        ]
        await asyncio.gather(*(p.enrol() for p in participants))
        runs = [asyncio.create_task(p.run()) for p in participants]
        records = [p.record for p in participants]
        while sum(len(r.acknowledged) for r in records) < STOP_AFTER_SUBMISSIONS:
            if all(run.done() for run in runs):
                break
            await asyncio.sleep(0.01)
        before_stop = {(r.external_id, phase) for r in records for phase in r.acknowledged}
        await asyncio.to_thread(postgres.stop)
        token = records[0].token
        assert token is not None
        answers = await asyncio.to_thread(_probe_while_down, server, token)
        await asyncio.to_thread(postgres.start)
        await asyncio.gather(*runs)
    return records, before_stop, log, answers


@pytest.mark.slow
def test_a_stopped_database_answers_503_and_loses_nothing(
    postgres: ThrowAwayPostgres, tmp_path: Path
) -> None:
    database_url = postgres.url("study")
    server = LiveServer(
        database_url, tmp_path, env={"TEACHLAB_ADMIN_TOKEN": secrets.token_urlsafe(32)}
    )
    server.start()
    try:
        records, before_stop, log, answers = asyncio.run(_run_with_an_outage(server, postgres))
        assert httpx.get(f"{server.base_url}/healthz").status_code == 200
    finally:
        server.stop()

    # While it was down: 503 with Retry-After for everything, quickly, /healthz included.
    assert [status for status, _, _ in answers] == [503] * len(answers), answers
    assert all(int(retry_after) > 0 for _, retry_after, _ in answers)
    assert max(seconds for _, _, seconds in answers) < ANSWER_WITHIN_SECONDS
    assert log.unavailable > 0, "no participant's request met the outage"
    assert not log.errors, log.errors[:3]
    # The fault is in the server's log once when it began and once when it ended.
    server_log = server.log_path.read_text()
    assert server_log.count("database fault: The study's database does not answer") == 1, (
        server.log_tail(40)
    )
    assert server_log.count("database fault over") == 1, server.log_tail(40)
    assert "Traceback" not in server_log, server.log_tail(60)

    engine = create_db_engine(database_url)
    try:
        with Session(engine) as session:
            ids = dict(session.execute(select(Participant.external_id, Participant.id)).all())
            stored = Counter(
                session.execute(select(Submission.participant_id, Submission.phase)).all()
            )
            logged = Counter(
                session.execute(
                    select(Event.participant_id, Event.phase).where(Event.kind == "submission")
                ).all()
            )
        report = verify_database(engine)
    finally:
        engine.dispose()
    assert all(stored[(ids[external_id], phase)] == 1 for external_id, phase in before_stop)
    assert all(record.completed for record in records)
    expected = {(ids[r.external_id], phase) for r in records for phase in range(1, PHASES + 1)}
    assert set(stored) == expected and set(stored.values()) == {1}
    assert set(logged) == expected and set(logged.values()) == {1}
    assert report.intact, [str(finding) for finding in report.findings]
