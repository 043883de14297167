"""Whether the database answers, for ``GET /healthz``."""

from __future__ import annotations

import logging

from sqlalchemy import Engine, select
from sqlalchemy.exc import SQLAlchemyError

from app.db import reading
from app.models import Participant

logger = logging.getLogger(__name__)


def database_problem(engine: Engine) -> str | None:
    """None when a read of the participant table succeeds, else what went wrong.

    Reading a study table rather than ``SELECT 1`` also catches a database that was
    never migrated (or an empty file SQLite created in the wrong folder). The read
    takes no write lock, so a health probe never queues behind a submission. The
    driver's own message is logged, not returned: it can name hosts and users.
    """
    try:
        with reading(engine).connect() as connection:
            connection.execute(select(Participant.id).limit(1)).all()
    except SQLAlchemyError as exc:
        logger.warning("health check: the database does not answer: %s", exc)
        return f"the database does not answer ({type(exc).__name__})"
    return None
