"""The event log: what the browser reports is appended, and the hash chain shows tampering."""

from __future__ import annotations

import hashlib
import itertools
import json

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker
from study_client import ORDINARY, Enrolled, submit

from app.models import Event
from app.services.events import GENESIS_HASH, first_broken_event

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend


def _post(client: TestClient, enrolled: Enrolled, body: dict) -> int:
    return client.post(
        "/api/participants/me/events", json=body, headers=enrolled.headers
    ).status_code


def _all(db: sessionmaker[Session]) -> list[Event]:
    with db() as session:
        return list(session.scalars(select(Event).order_by(Event.id)))


def test_client_events_are_stored_in_order(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    bodies = [
        {"kind": "page_view", "phase": None, "detail": {"page": "instructions"}},
        {"kind": "trial_shown", "phase": 1},
        {"kind": "blur", "phase": 1, "detail": {"hidden": True}},
        {"kind": "focus", "phase": 1},
        {"kind": "slider_move", "phase": 1, "detail": {"slider": "q_1", "value": 0.5}},
    ]
    assert [_post(client, participant, body) for body in bodies] == [204] * 5
    mine = [e for e in _all(db) if e.participant_id == participant.participant_id]
    logged = [(e.kind, e.phase, e.payload) for e in mine if e.kind != "consent"]
    assert logged == [(b["kind"], b["phase"], b.get("detail")) for b in bodies]
    assert all(e.created_at.tzinfo is not None for e in mine)
    times = [e.created_at for e in mine]
    assert times == sorted(times)


def test_each_hash_is_sha256_of_the_previous_hash_and_the_row(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    _post(client, participant, {"kind": "focus", "phase": 1, "detail": {"a": [1, 2.5]}})
    submit(client, participant, 1, ORDINARY)
    events = _all(db)
    assert events[0].prev_hash == GENESIS_HASH
    for before, event in itertools.pairwise(events):
        assert event.prev_hash == before.hash
    for event in events:
        row = {
            "participant_id": event.participant_id,
            "kind": event.kind,
            "phase": event.phase,
            "payload": event.payload,
            "created_at": event.created_at.isoformat(),
        }
        text = json.dumps(row, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
        assert event.hash == hashlib.sha256((event.prev_hash + text).encode()).hexdigest()
    with db() as session:
        assert first_broken_event(session) is None


def test_an_edited_or_deleted_row_breaks_the_chain(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    for phase in (1, 2, 3, 4):
        submit(client, participant, phase, ORDINARY)
    events = _all(db)
    submissions = [event for event in events if event.kind == "submission"]
    edited, deleted = submissions[0], submissions[1]
    after_deleted = events[events.index(deleted) + 1]

    with db() as session:
        row = session.get(Event, edited.id)
        row.payload = {**row.payload, "points": [[0.0, 0.0], [0.0, 0.0]]}
        session.commit()
        assert first_broken_event(session) == edited.id

        row.payload = edited.payload  # put it back: the chain is whole again
        session.commit()
        assert first_broken_event(session) is None

        session.delete(session.get(Event, deleted.id))
        session.commit()
        assert first_broken_event(session) == after_deleted.id
