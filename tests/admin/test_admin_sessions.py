"""Signed-out sessions: recorded once, asked for by id, forgotten once their cookie expires."""

from __future__ import annotations

from datetime import timedelta

import pytest
from sqlalchemy import Engine, func, select
from sqlalchemy.orm import Session

from app.db import utcnow
from app.models import AdminSessionEnd
from app.services.admin_auth import SESSION_MAX_AGE_SECONDS
from app.services.admin_sessions import end_session, session_ended

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend


def _rows(engine: Engine) -> int:
    with Session(engine) as session:
        return session.scalar(select(func.count()).select_from(AdminSessionEnd)) or 0


def test_an_ended_session_is_known_and_ending_it_again_is_harmless(engine: Engine) -> None:
    now = utcnow()
    with Session(engine) as session:
        end_session(session, "session-a", now)
        end_session(session, "session-a", now)
        session.commit()
    assert session_ended(engine, "session-a")
    assert not session_ended(engine, "session-b")
    assert _rows(engine) == 1


def test_rows_of_sessions_whose_cookies_expired_are_removed(engine: Engine) -> None:
    long_ago = utcnow() - timedelta(seconds=2 * SESSION_MAX_AGE_SECONDS)
    with Session(engine) as session:
        end_session(session, "old", long_ago)
        session.commit()
        end_session(session, "new", utcnow())
        session.commit()
    assert not session_ended(engine, "old")  # its cookie is refused for its age anyway
    assert session_ended(engine, "new")
    assert _rows(engine) == 1
