"""The append-only event log, hash-chained so that an edit or a deletion shows.

Each row stores ``prev_hash`` (the hash of the row before it, or 64 zeros for the first)
and ``hash = sha256(prev_hash + canonical JSON of the row)``, where the row is its
participant, kind, phase, payload and creation time. Changing any of those in any row, or
deleting or reordering rows, breaks the chain from that row on (:func:`first_broken_event`);
cutting rows off the end is seen by comparing the last hash with one noted earlier (a backup).
"""

from __future__ import annotations

import hashlib
import json
from datetime import datetime
from typing import Any, cast

from sqlalchemy import Table, insert, select
from sqlalchemy.orm import Session

from app.db import lock_for_update
from app.models import Event

GENESIS_HASH = "0" * 64
# Advisory lock key (PostgreSQL) for appending to the chain; any constant unique to it.
EVENT_CHAIN_LOCK = 0x7465_6163_6801


def canonical_json(value: Any) -> str:
    """Sorted keys, no spaces, UTF-8, no NaN: the same text for the same data on every run."""
    return json.dumps(
        value, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    )


def event_hash(
    prev_hash: str,
    *,
    participant_id: int | None,
    kind: str,
    phase: int | None,
    payload: dict[str, Any] | None,
    created_at: datetime,
) -> str:
    row = {
        "participant_id": participant_id,
        "kind": kind,
        "phase": phase,
        "payload": payload,
        "created_at": created_at.isoformat(),
    }
    return hashlib.sha256((prev_hash + canonical_json(row)).encode()).hexdigest()


# A declarative class's table is typed as any FromClause; Event's is the Table it declares.
_EVENTS = cast(Table, Event.__table__)
# Built once: constructing a statement costs more than SQLite takes to run it.
_LAST_HASH = select(_EVENTS.c.hash).order_by(_EVENTS.c.id.desc()).limit(1)
_INSERT_EVENT = insert(_EVENTS)


def append_event(
    session: Session,
    *,
    participant_id: int | None,
    kind: str,
    phase: int | None,
    payload: dict[str, Any] | None,
    created_at: datetime,
) -> None:
    """Add one row at the end of the chain (committed with the caller's transaction).

    The chain's end is read and the row inserted with Core statements on the session's
    connection: the log is append-only, so nothing needs an ORM object, and the ORM's
    execution (and its unit of work) would double the cost of every logged request.
    """
    lock_for_update(session, EVENT_CHAIN_LOCK)
    session.flush()  # rows the caller added so far come before this one in the chain
    connection = session.connection()
    prev_hash = connection.scalar(_LAST_HASH) or GENESIS_HASH
    row = {
        "participant_id": participant_id,
        "kind": kind,
        "phase": phase,
        "payload": payload,
        "created_at": created_at,
    }
    row_hash = event_hash(
        prev_hash,
        participant_id=participant_id,
        kind=kind,
        phase=phase,
        payload=payload,
        created_at=created_at,
    )
    connection.execute(_INSERT_EVENT, {**row, "prev_hash": prev_hash, "hash": row_hash})


def recomputed_hash(event: Event) -> str:
    """What ``event.hash`` must be for the row's content and its stored link."""
    return event_hash(
        event.prev_hash,
        participant_id=event.participant_id,
        kind=event.kind,
        phase=event.phase,
        payload=event.payload,
        created_at=event.created_at,
    )


def first_broken_event(session: Session) -> int | None:
    """The id of the first row whose link or content does not match, or None if intact."""
    expected_prev = GENESIS_HASH
    for event in session.scalars(select(Event).order_by(Event.id)):
        if event.prev_hash != expected_prev or event.hash != recomputed_hash(event):
            return event.id
        expected_prev = event.hash
    return None
