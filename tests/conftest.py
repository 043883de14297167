"""A fresh database per test, the app wired to it, and a client that acts as participants.

Every test runs on a temporary SQLite file. A test marked ``every_backend`` (one whose
subject is what the database does: locks, transactions, constraints, SQL aggregates,
integer ranges, migrations, faults) runs again on a fresh PostgreSQL database when
``TEACHLAB_TEST_POSTGRES_URL`` names a server (scripts/test starts a throw-away one). The
rest (page wording, validation, the science, security headers...) gives the same answer on
either, so it runs once.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from quick_tier import refusing_new_processes
from sqlalchemy import Engine, create_engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, Enrolled, app_on, enrol_in_group

import app.models  # noqa: F401 (registers the tables)
from app.config import Settings
from app.db import Base, create_db_engine, reading

POSTGRES_URL = os.environ.get("TEACHLAB_TEST_POSTGRES_URL")
BACKENDS = ["sqlite", "postgresql"] if POSTGRES_URL else ["sqlite"]
# scripts/test --quick: the tests that need no browser and no second process, in the
# pytest workers alone (see pytest_configure).
QUICK_TIER = os.environ.get("TEACHLAB_QUICK_TIER") == "1"


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item) -> Iterator[object]:
    """In the quick tier no test may start a process: one that does (a server, the CLI, a
    tool), or whose fixtures do, must be marked ``process`` so that only the full run runs
    it. The mark is kept true by refusing every new process while a test runs, so a test
    that lacks it fails at once and says which mark it needs, instead of making the quick
    tier slow unnoticed."""
    if not QUICK_TIER:
        return (yield)

    with refusing_new_processes(item.nodeid):
        return (yield)


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    """Run the tests of a database on SQLite, and those marked ``every_backend`` on each
    backend (the test ids keep naming it: ``[sqlite]``, ``[postgresql]``)."""
    if "database_url" in metafunc.fixturenames:
        every = metafunc.definition.get_closest_marker("every_backend") is not None
        metafunc.parametrize("database_url", BACKENDS if every else ["sqlite"], indirect=True)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Put each test in its module's xdist group, so a module's live server, browser and
    apps are started once (scripts/test runs ``--dist loadgroup``); a module that tests
    every study file is split into a group per file (``study_file`` marker), so the
    workers share its files. The groups with browser or slow tests go first: ending the
    run on short groups keeps both workers busy to the end (scripts/test passes
    ``--no-loadscope-reorder``, without which xdist would reorder the groups by their
    number of tests)."""
    group_of: dict[str, str] = {}
    for item in items:
        group = item.nodeid.split("::", 1)[0]
        study_file = item.get_closest_marker("study_file")
        if study_file is not None:
            group += f"::{Path(study_file.args[0]).stem}"
        item.add_marker(pytest.mark.xdist_group(group))
        group_of[item.nodeid] = group
    first = {
        group_of[item.nodeid]
        for item in items
        if item.get_closest_marker("browser") or item.get_closest_marker("slow")
    }
    items.sort(key=lambda item: group_of[item.nodeid] not in first)  # stable: order kept


@pytest.fixture
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database of the test's backend, removed after the test."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'study.db'}"
        return
    assert POSTGRES_URL is not None
    # A schema of its own per test (cheaper than a database): every connection of the test
    # finds its tables there first through the search_path.
    schema = f"teachlab_test_{uuid.uuid4().hex[:12]}"
    server = create_engine(POSTGRES_URL, isolation_level="AUTOCOMMIT")
    with server.connect() as connection:
        connection.execute(text(f'CREATE SCHEMA "{schema}"'))
    url = make_url(POSTGRES_URL).update_query_dict({"options": f"-csearch_path={schema}"})
    try:
        yield url.render_as_string(hide_password=False)
    finally:
        with server.connect() as connection:
            connection.execute(text(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE'))
        server.dispose()


@pytest.fixture
def engine(database_url: str) -> Iterator[Engine]:
    """The study's tables on the fresh database (the migration test checks they agree)."""
    engine = create_db_engine(database_url)
    Base.metadata.create_all(engine)
    yield engine
    engine.dispose()


@pytest.fixture
def db(engine: Engine) -> sessionmaker[Session]:
    """Opens sessions for looking at (or tampering with) what the server stored.

    Each ``with db() as session:`` is a new transaction, so it sees the latest rows; it
    reads without taking SQLite's write lock, so the app is never kept waiting.
    """
    return sessionmaker(reading(engine), expire_on_commit=False)


@pytest.fixture
def settings(database_url: str) -> Settings:
    return Settings(database_url=database_url, admin_token="test-admin-token-0123456789abcdef")


@pytest.fixture
def web_app(settings: Settings, engine: Engine) -> Iterator[FastAPI]:
    application = app_on(settings, engine)
    yield application
    application.state.engine.dispose()


@pytest.fixture
def client(web_app: FastAPI) -> Iterator[TestClient]:
    """An httpx client on the app; it keeps cookies like a browser."""
    with TestClient(web_app, base_url=BASE_URL) as test_client:
        yield test_client


@pytest.fixture
def participant(client: TestClient, db: sessionmaker[Session]) -> Enrolled:
    """A consenting participant of the control group (never guided in the paper's study)."""
    return enrol_in_group(client, db, "control")


@pytest.fixture
def target_participant(client: TestClient, db: sessionmaker[Session]) -> Enrolled:
    """A consenting participant of the target group (guided in P3)."""
    return enrol_in_group(client, db, "target")
