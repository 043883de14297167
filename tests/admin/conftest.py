"""The experimenter's credentials on top of the shared app and database fixtures."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from study_client import BASE_URL

from app.config import Settings


@pytest.fixture
def admin_token(settings: Settings) -> str:
    assert settings.admin_token is not None
    return settings.admin_token.get_secret_value()


@pytest.fixture
def bearer(admin_token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {admin_token}"}


@pytest.fixture
def browser_client(web_app: FastAPI) -> Iterator[TestClient]:
    """Like ``client``, but shows redirects instead of following them, as the tests check them."""
    with TestClient(web_app, base_url=BASE_URL, follow_redirects=False) as test_client:
        yield test_client
