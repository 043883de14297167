"""Signed-out experimenter sessions: a copied session cookie opens nothing after sign-out.

The session cookie is signed (``app.services.admin_auth``) and would otherwise stay valid
for its 12 hours wherever a copy of it went. Signing out records its session id here
(hashed), and every cookie-authenticated request asks whether its session has ended.
"""

from __future__ import annotations

import hashlib
from datetime import datetime, timedelta

from sqlalchemy import Engine, delete, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from app.db import reading
from app.models import AdminSessionEnd
from app.services.admin_auth import SESSION_MAX_AGE_SECONDS


def _hash(session_id: str) -> str:
    return hashlib.sha256(session_id.encode()).hexdigest()


def end_session(session: Session, session_id: str, now: datetime) -> None:
    """Record that ``session_id`` is signed out (again is harmless); the caller commits.

    Rows of sessions whose cookies have expired anyway are removed on the way.
    """
    session.execute(delete(AdminSessionEnd).where(AdminSessionEnd.expires_at < now))
    values = {
        "session_id_hash": _hash(session_id),
        "ended_at": now,
        "expires_at": now + timedelta(seconds=SESSION_MAX_AGE_SECONDS),
    }
    insert = postgresql.insert if session.get_bind().dialect.name == "postgresql" else sqlite.insert
    session.execute(insert(AdminSessionEnd).values(values).on_conflict_do_nothing())


def session_ended(engine: Engine, session_id: str) -> bool:
    """Whether ``session_id`` has been signed out (a short read of its own)."""
    ended = select(AdminSessionEnd.session_id_hash).where(
        AdminSessionEnd.session_id_hash == _hash(session_id)
    )
    with reading(engine).connect() as connection:
        return connection.scalar(ended) is not None
