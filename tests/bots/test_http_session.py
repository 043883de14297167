"""A bot's HTTP session against the real app: what the server refuses, the bot reports."""

from __future__ import annotations

import asyncio
from pathlib import Path

import httpx
import numpy as np
import pytest
from pydantic import SecretStr

from app.bots.http import HttpSession, PilotError, Playbacks
from app.bots.session import ProtocolError
from app.config import get_settings
from app.db import migrate_to_head
from app.main import create_app


@pytest.fixture
def api_client(tmp_path: Path) -> httpx.AsyncClient:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    migrate_to_head(url)
    settings = get_settings().model_copy(
        update={"database_url": url, "admin_token": SecretStr("a" * 43)}
    )
    app = create_app(settings)
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://test")


def test_server_refuses_a_score_outside_a_guided_trial(api_client: httpx.AsyncClient) -> None:
    async def ask_in_phase_one() -> None:
        async with api_client as client:
            session = await HttpSession.join(client, "curious-bot", Playbacks(client))
            trial = await session.next_trial()
            assert trial is not None and not trial.guided
            await session.score(np.array([[1.0, 1.0], [-1.0, 1.0]]))

    with pytest.raises(ProtocolError, match="409"):
        asyncio.run(ask_in_phase_one())


def test_bot_waits_out_a_rate_limit() -> None:
    answers = iter(
        [
            httpx.Response(429, headers={"Retry-After": "0"}, json={"detail": "slow down"}),
            httpx.Response(200, json={"score": 42.5}),
        ]
    )
    seen: list[str] = []

    def server(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers["Authorization"])
        return next(answers)

    async def check() -> float:
        transport = httpx.MockTransport(server)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            session = HttpSession(client, "tok", Playbacks(client))
            return await session.score(np.array([[1.0, 1.0], [-1.0, 1.0]]))

    assert asyncio.run(check()) == 42.5
    assert seen == ["Bearer tok", "Bearer tok"]


def test_other_server_errors_name_the_request() -> None:
    def server(request: httpx.Request) -> httpx.Response:
        return httpx.Response(422, json={"detail": "points[0].q: out of range"})

    async def submit() -> None:
        transport = httpx.MockTransport(server)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            await HttpSession(client, "tok", Playbacks(client)).score(np.zeros((2, 2)))

    with pytest.raises(PilotError, match=r"POST /api/participants/me/score: 422 points\[0\]\.q"):
        asyncio.run(submit())
