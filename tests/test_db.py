"""Transactions: a reader never queues behind a writer, and a writer holds the write lock."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db import Base, begin_reading, create_db_engine, utcnow
from app.models import Event

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

# Far below the busy timeout (30 s): a reader that queued on the writer would miss it.
READER_SECONDS = 5.0


def _event() -> Event:
    return Event(kind="focus", created_at=utcnow(), prev_hash="0" * 64, hash="1" * 64)


def test_a_reader_reads_its_snapshot_while_a_writer_holds_the_lock(tmp_path: Path) -> None:
    engine = create_db_engine(f"sqlite:///{tmp_path / 'study.db'}")
    Base.metadata.create_all(engine)
    seen: list[int] = []
    try:
        with Session(engine) as writer:
            writer.add(_event())
            writer.flush()  # BEGIN IMMEDIATE: the write lock is held until the commit

            def read() -> None:
                with Session(engine) as reader:
                    begin_reading(reader)
                    seen.append(reader.scalar(select(func.count()).select_from(Event)) or 0)

            thread = threading.Thread(target=read)
            thread.start()
            thread.join(READER_SECONDS)
            assert not thread.is_alive(), "the reader waited for the writer"
            assert seen == [0]  # the uncommitted row is not in its snapshot
            writer.commit()
    finally:
        engine.dispose()


def test_begin_reading_must_start_the_transaction(tmp_path: Path) -> None:
    engine = create_db_engine(f"sqlite:///{tmp_path / 'study.db'}")
    Base.metadata.create_all(engine)
    try:
        with Session(engine) as session:
            session.scalar(select(func.count()).select_from(Event))
            with pytest.raises(RuntimeError, match="must start the transaction"):
                begin_reading(session)
    finally:
        engine.dispose()
