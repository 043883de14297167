"""``GET /healthz``: 200 while the database answers, 503 as soon as it does not."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine

from app.db import create_db_engine, get_engine

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend


def test_healthy_when_the_database_answers(client: TestClient) -> None:
    response = client.get("/healthz")
    assert response.status_code == 200
    assert response.json() == {"status": "ok"}


@pytest.fixture
def unreachable(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Engine]:
    engine = create_db_engine(request.param.format(tmp=tmp_path))
    yield engine
    engine.dispose()


@pytest.mark.parametrize(
    "unreachable",
    [
        # A server that is not there (port 1 on loopback refuses at once).
        "postgresql+psycopg://teachlab:secret@127.0.0.1:1/study",
        # A SQLite file in a folder that does not exist.
        "sqlite:///{tmp}/gone/study.db",
        # A database that was never migrated.
        "sqlite:///{tmp}/empty.db",
    ],
    indirect=True,
    ids=["postgresql-down", "sqlite-missing", "sqlite-not-migrated"],
)
def test_unavailable_when_the_database_does_not_answer(
    web_app: FastAPI, unreachable: Engine
) -> None:
    web_app.dependency_overrides[get_engine] = lambda: unreachable
    with TestClient(web_app) as client:
        response = client.get("/healthz")
    assert response.status_code == 503
    body = response.json()
    assert body["status"] == "unavailable"
    assert "does not answer" in body["detail"]
    # The driver's message (hosts, users, paths) stays in the server's log.
    assert "secret" not in response.text and "127.0.0.1" not in response.text


def test_recovers_when_the_database_comes_back(web_app: FastAPI, tmp_path: Path) -> None:
    down = create_db_engine(f"sqlite:///{tmp_path}/gone/study.db")
    with TestClient(web_app) as client:
        web_app.dependency_overrides[get_engine] = lambda: down
        assert client.get("/healthz").status_code == 503
        del web_app.dependency_overrides[get_engine]
        assert client.get("/healthz").status_code == 200
    down.dispose()
