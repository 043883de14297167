"""SIGKILL the server in the middle of a run, restart it on the same database, finish.

The participants are scripted clients that resend a request that failed in transport,
unchanged, until the server answers again, as a browser's retry would. The server is
killed (its whole process group, no shutdown) once a third of the submissions have been
acknowledged, and restarted on the same database while the clients keep retrying.
"""

from __future__ import annotations

import asyncio
import secrets
from collections import Counter
from pathlib import Path

import httpx
import numpy as np
import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.bots.live_server import LiveServer
from app.bots.scripted import ParticipantRecord, RequestLog, ScriptedParticipant
from app.db import create_db_engine
from app.models import Event, Participant, Submission
from app.services.integrity import verify_database

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = [pytest.mark.every_backend, pytest.mark.process]

PARTICIPANTS = 12
PHASES = 6
KILL_AFTER_SUBMISSIONS = PARTICIPANTS * PHASES // 3
RETRY_SECONDS = 120.0


async def _run_with_a_kill(
    server: LiveServer,
) -> tuple[list[ParticipantRecord], set[tuple[str, int]], RequestLog]:
    """(what each client was told, the (participant, phase) acknowledged before the kill)."""
    log = RequestLog()
    async with httpx.AsyncClient(base_url=server.base_url, timeout=60.0) as client:
        rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(6).spawn(PARTICIPANTS)]
        participants = [
            ScriptedParticipant(client, log, f"kill-{k}", rng, retry_seconds=RETRY_SECONDS)
            for k, rng in enumerate(rngs)
        ]
        await asyncio.gather(*(p.enrol() for p in participants))
        runs = [asyncio.create_task(p.run()) for p in participants]
        records = [p.record for p in participants]
        while sum(len(r.acknowledged) for r in records) < KILL_AFTER_SUBMISSIONS:
            if all(run.done() for run in runs):  # they failed (gather below says why)
                break
            await asyncio.sleep(0.01)
        # Nothing runs between taking this snapshot and the kill (one event loop).
        before_kill = {(r.external_id, phase) for r in records for phase in r.acknowledged}
        server.kill()
        await asyncio.to_thread(server.start)
        await asyncio.gather(*runs)
    return records, before_kill, log


@pytest.mark.slow
def test_a_killed_server_loses_nothing_and_everyone_finishes(
    database_url: str, tmp_path: Path
) -> None:
    server = LiveServer(
        database_url, tmp_path, env={"TEACHLAB_ADMIN_TOKEN": secrets.token_urlsafe(32)}
    )
    server.start()
    try:
        records, before_kill, log = asyncio.run(_run_with_a_kill(server))
    finally:
        server.stop()

    assert len(before_kill) < PARTICIPANTS * PHASES  # the kill came mid-run
    assert log.retries > 0, "no request was cut off by the kill"
    assert not log.errors, log.errors[:3]
    engine = create_db_engine(database_url)
    try:
        with Session(engine) as session:
            ids = dict(session.execute(select(Participant.external_id, Participant.id)).all())
            completed = session.scalars(
                select(Participant.external_id).where(Participant.completed_at.is_not(None))
            ).all()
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

    # Every submission acknowledged before the kill survived it.
    assert all(stored[(ids[external_id], phase)] == 1 for external_id, phase in before_kill)
    # Every participant resumed with the token they had and finished; retries stored nothing
    # twice, neither a submission nor its event.
    assert all(record.completed for record in records)
    assert sorted(completed) == sorted(record.external_id for record in records)
    expected = {(ids[r.external_id], phase) for r in records for phase in range(1, PHASES + 1)}
    assert set(stored) == expected and set(stored.values()) == {1}
    assert set(logged) == expected and set(logged.values()) == {1}
    assert report.intact, [str(finding) for finding in report.findings]
