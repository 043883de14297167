"""``GET /healthz``: whether this server can work, for a load balancer or a HEALTHCHECK.

It answers 200 only when the database answers a query on the study's own tables and no
write fault is going on, so a server whose database is gone, locked out, full or never
migrated is taken out of rotation (503) instead of losing submissions.
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Request, status
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy import Engine

from app.db import get_engine
from app.services.health import RETRY_AFTER_SECONDS, DatabaseFaults, database_problem

router = APIRouter(tags=["operations"])


class Healthy(BaseModel):
    status: Literal["ok"]


class Unhealthy(BaseModel):
    status: Literal["unavailable"]
    detail: str


async def get_database_faults(request: Request) -> DatabaseFaults:
    return request.app.state.database_faults


@router.get(
    "/healthz",
    response_model=Healthy,
    responses={
        503: {"model": Unhealthy, "description": "the database does not answer, or cannot write"}
    },
)
def healthz(
    engine: Annotated[Engine, Depends(get_engine)],
    faults: Annotated[DatabaseFaults, Depends(get_database_faults)],
) -> JSONResponse:
    """``{"status": "ok"}`` when the database works; 503 with the reason when not."""
    problem = database_problem(engine, faults)
    if problem is None:
        return JSONResponse({"status": "ok"})
    return JSONResponse(
        {"status": "unavailable", "detail": problem},
        status_code=status.HTTP_503_SERVICE_UNAVAILABLE,
        headers={"Retry-After": str(RETRY_AFTER_SECONDS)},
    )
