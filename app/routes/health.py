"""``GET /healthz``: whether this server can work, for a load balancer or a HEALTHCHECK.

It answers 200 only when the database answers a query on the study's own tables, so a
server whose database is gone, locked out or never migrated is taken out of rotation
(503) instead of losing submissions.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, status
from fastapi.responses import JSONResponse
from sqlalchemy import Engine

from app.db import get_engine
from app.services.health import database_problem

router = APIRouter(tags=["operations"])


@router.get(
    "/healthz",
    responses={503: {"description": "the database does not answer"}},
)
def healthz(engine: Annotated[Engine, Depends(get_engine)]) -> JSONResponse:
    """``{"status": "ok"}`` when the database answers; 503 with the reason when not."""
    problem = database_problem(engine)
    if problem is None:
        return JSONResponse({"status": "ok"})
    return JSONResponse(
        {"status": "unavailable", "detail": problem},
        status_code=status.HTTP_503_SERVICE_UNAVAILABLE,
    )
