"""Permuted-block assignment: reproducible, balanced, safe under load, dropouts replaced."""

from __future__ import annotations

import multiprocessing
import threading
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from datetime import timedelta

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker
from study_client import ORDINARY, enrol, enrol_directly, submit

from app.config import Settings
from app.db import utcnow
from app.design import default_design
from app.models import AssignmentSlot, Participant
from app.services.events import first_broken_event
from app.services.protocol import block_groups, release_inactive_slots

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

GROUPS = ("target", "control")


def _slots(db: sessionmaker[Session]) -> list[AssignmentSlot]:
    with db() as session:
        return list(session.scalars(select(AssignmentSlot).order_by(AssignmentSlot.slot)))


def _assert_blocks_balanced(slots: list[AssignmentSlot], block_size: int = 4) -> None:
    assert [slot.slot for slot in slots] == list(range(len(slots)))
    for start in range(0, len(slots) - len(slots) % block_size, block_size):
        block = Counter(slot.group for slot in slots[start : start + block_size])
        assert block == {"target": block_size // 2, "control": block_size // 2}


@pytest.mark.parametrize("block_size", [2, 4, 8])
def test_every_block_holds_each_group_equally(block_size: int) -> None:
    for block in range(20):
        groups = block_groups(GROUPS, block_size, seed=7, block=block)
        assert Counter(groups) == {"target": block_size // 2, "control": block_size // 2}


def test_the_sequence_is_reproducible_from_the_seed_and_varies_between_blocks() -> None:
    first = [block_groups(GROUPS, 4, seed=11, block=b) for b in range(30)]
    assert first == [block_groups(GROUPS, 4, seed=11, block=b) for b in range(30)]
    assert len({tuple(block) for block in first}) > 1  # not one fixed pattern
    assert first != [block_groups(GROUPS, 4, seed=12, block=b) for b in range(30)]


def test_arrivals_follow_the_seeded_blocks(
    client: TestClient, db: sessionmaker[Session], settings: Settings
) -> None:
    arrivals = [enrol(client, db) for _ in range(12)]
    expected = [
        group
        for block in range(3)
        for group in block_groups(GROUPS, 4, settings.assignment_seed, block)
    ]
    assert [arrival.group for arrival in arrivals] == expected
    slots = _slots(db)
    _assert_blocks_balanced(slots)
    assert [slot.participant_id for slot in slots] == [a.participant_id for a in arrivals]
    with db() as session:
        for arrival in arrivals:
            row = session.get(Participant, arrival.participant_id)
            assert row.assigned_at is not None and row.assigned_at.tzinfo is not None


def _make_inactive(db: sessionmaker[Session], participant_id: int, minutes: float) -> None:
    with db() as session:
        session.execute(
            update(Participant)
            .where(Participant.id == participant_id)
            .values(last_seen_at=utcnow() - timedelta(minutes=minutes))
        )
        session.commit()


def test_an_inactive_participant_releases_their_slot_to_the_next_arrival(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    first, second, third = (enrol(client, db) for _ in range(3))
    _make_inactive(db, second.participant_id, minutes=61)  # the default timeout is 60
    _make_inactive(db, third.participant_id, minutes=59)

    newcomer = enrol(client, db)

    slots = _slots(db)
    assert [slot.participant_id for slot in slots] == [
        first.participant_id,
        newcomer.participant_id,
        third.participant_id,
    ]
    assert newcomer.group == second.group  # the released place, so the block stays balanced
    assert slots[1].released_at is None
    # The dropout can still come back and go on; they just no longer count in the balance.
    assert client.get("/api/participants/me", headers=second.headers).status_code == 200


def test_a_finished_participant_keeps_their_place(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    finisher = enrol(client, db)
    for phase in range(1, 7):
        submit(client, finisher, phase, ORDINARY)
    _make_inactive(db, finisher.participant_id, minutes=24 * 60)

    newcomer = enrol(client, db)

    assert [slot.participant_id for slot in _slots(db)] == [
        finisher.participant_id,
        newcomer.participant_id,
    ]


def test_groups_stay_balanced_among_finishers_despite_dropouts(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    finishers = []
    for arrival in range(16):
        enrolled = enrol(client, db)
        if arrival % 3 == 1:  # drops out and is never seen again
            _make_inactive(db, enrolled.participant_id, minutes=120)
            continue
        for phase in range(1, 7):
            submit(client, enrolled, phase, ORDINARY)
        finishers.append(enrolled)
    while len(finishers) % 4:
        enrolled = enrol(client, db)
        for phase in range(1, 7):
            submit(client, enrolled, phase, ORDINARY)
        finishers.append(enrolled)

    counts = Counter(finisher.group for finisher in finishers)
    assert counts["target"] == counts["control"]


def test_simultaneous_arrivals_in_threads_never_share_a_slot(
    database_url: str, engine, db: sessionmaker[Session], settings: Settings
) -> None:
    arrivals = 24
    start = threading.Barrier(6)

    def enrol_four(_: int) -> list[int]:
        start.wait()
        return enrol_directly(database_url, 4, settings.assignment_seed)

    with ThreadPoolExecutor(max_workers=6) as pool:
        ids = [pid for batch in pool.map(enrol_four, range(6)) for pid in batch]

    assert len(set(ids)) == arrivals
    slots = _slots(db)
    assert sorted(slot.participant_id for slot in slots) == sorted(ids)
    _assert_blocks_balanced(slots)
    with db() as session:
        assert first_broken_event(session) is None


@pytest.mark.slow
@pytest.mark.process
def test_simultaneous_arrivals_in_processes_never_share_a_slot(
    database_url: str, engine, db: sessionmaker[Session], settings: Settings
) -> None:
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=3, mp_context=context) as pool:
        futures = [
            pool.submit(enrol_directly, database_url, 8, settings.assignment_seed) for _ in range(3)
        ]
        ids = [pid for future in futures for pid in future.result()]

    assert len(set(ids)) == 24
    slots = _slots(db)
    assert sorted(slot.participant_id for slot in slots) == sorted(ids)
    _assert_blocks_balanced(slots)
    with db() as session:
        assert first_broken_event(session) is None


def test_a_returning_dropout_takes_a_free_slot_of_their_group_back(
    client: TestClient, db: sessionmaker[Session], engine
) -> None:
    dropout, other = enrol(client, db), enrol(client, db)
    _make_inactive(db, dropout.participant_id, minutes=90)
    with Session(engine) as session:  # what the next arrival's enrolment does first
        assert release_inactive_slots(session, default_design(), utcnow()) == [
            dropout.participant_id
        ]
        session.commit()
    assert _slots(db)[0].participant_id is None

    assert client.get("/api/participants/me", headers=dropout.headers).status_code == 200

    slots = _slots(db)
    assert [slot.participant_id for slot in slots] == [dropout.participant_id, other.participant_id]
    assert slots[0].group == dropout.group and slots[0].released_at is None
    newcomer = enrol(client, db)
    assert [slot.participant_id for slot in _slots(db)][2] == newcomer.participant_id


def test_a_returning_dropout_whose_place_was_taken_goes_on_without_one(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    dropout = enrol(client, db)
    _make_inactive(db, dropout.participant_id, minutes=90)
    replacement = enrol(client, db)

    response = client.get("/api/participants/me", headers=dropout.headers)

    assert response.status_code == 200
    assert [slot.participant_id for slot in _slots(db)] == [replacement.participant_id]
