"""An app on a fresh SQLite file per test, with a known admin token."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from admin_helpers import ADMIN_TOKEN, BASE_URL
from fastapi import FastAPI
from fastapi.testclient import TestClient

from app.config import Settings
from app.db import migrate_to_head
from app.main import create_app


@pytest.fixture
def admin_settings(tmp_path: Path) -> Settings:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    migrate_to_head(url)
    return Settings(database_url=url, admin_token=ADMIN_TOKEN)


@pytest.fixture
def admin_app(admin_settings: Settings) -> FastAPI:
    return create_app(admin_settings)


@pytest.fixture
def client(admin_app: FastAPI) -> Iterator[TestClient]:
    with TestClient(admin_app, base_url=BASE_URL, follow_redirects=False) as test_client:
        yield test_client


@pytest.fixture
def bearer() -> dict[str, str]:
    return {"Authorization": f"Bearer {ADMIN_TOKEN}"}
