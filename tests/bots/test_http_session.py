"""A bot's HTTP session against the real app: what the server refuses, the bot reports."""

from __future__ import annotations

import asyncio
from pathlib import Path

import httpx
import numpy as np
import pytest
from pydantic import SecretStr

from app.bots.http import HttpSession, Playbacks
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
