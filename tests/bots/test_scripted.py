"""The scripted participant behind bench/load.py sends only points inside the box."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from numpy.typing import NDArray
from pydantic import SecretStr

from app.bots.scripted import ParticipantRecord, RequestLog, ScriptedParticipant, rounded_into
from app.config import get_settings
from app.db import migrate_to_head
from app.main import create_app

V_MAX = 5.0


@pytest.mark.parametrize(
    ("value", "decimals", "low", "high", "expected"),
    [
        (math.pi, 4, -math.pi, math.pi, math.pi),
        (-math.pi, 4, -math.pi, math.pi, -math.pi),
        (3.14159, 4, -math.pi, math.pi, math.pi),  # 3.1416 would be outside
        (-3.14159, 4, -math.pi, math.pi, -math.pi),
        (V_MAX, 2, -V_MAX, V_MAX, V_MAX),
        (-V_MAX, 2, -V_MAX, V_MAX, -V_MAX),
        (4.996, 2, -4.99, 4.99, 4.99),
        (1.23456, 4, -math.pi, math.pi, 1.2346),
    ],
)
def test_rounding_never_leaves_the_box(
    value: float, decimals: int, low: float, high: float, expected: float
) -> None:
    rounded = rounded_into(value, decimals, low, high)
    assert low <= rounded <= high
    assert rounded == expected


class _EdgeDraws:
    """Stands in for the participant's generator: draws a hair inside the ends of the range.

    The first point is near the upper bound, the second near the lower one; each rounds
    outside the box (3.1416 > pi) unless clipped after rounding.
    """

    def uniform(self, low: float, high: float, size: int) -> NDArray[np.float64]:
        hair = 1e-6 * (high - low)
        return np.resize([high - hair, low + hair], size)

    def exponential(self, scale: float) -> float:
        return 0.0


def test_a_participant_drawing_at_the_edges_is_never_refused(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    migrate_to_head(url)
    settings = get_settings().model_copy(
        update={"database_url": url, "admin_token": SecretStr("a" * 43)}
    )
    app = create_app(settings)
    log = RequestLog()
    draws: Any = _EdgeDraws()

    async def run() -> tuple[ParticipantRecord, list[tuple[float, float]]]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            participant = ScriptedParticipant(client, log, "edge", draws)
            domain = {"q": [-math.pi, math.pi], "qd": [-V_MAX, V_MAX]}
            points = participant._points({"domain": domain, "points_per_trial": 2})
            return await participant.run(), points

    record, points = asyncio.run(run())
    assert points == [(math.pi, V_MAX), (-math.pi, -V_MAX)]
    assert log.errors == []
    assert record.completed and sorted(record.acknowledged) == [1, 2, 3, 4, 5, 6]
