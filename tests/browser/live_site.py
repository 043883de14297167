"""A running teachlab server as the browser tests see it (imported by tests and conftest).

A module of its own, not conftest: ``from conftest import ...`` would find whichever
conftest.py pytest put on the path first.
"""

from __future__ import annotations

import os
import re
import secrets
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.config import Settings
from app.db import migrate_to_head
from app.main import create_app

SERVER_START_SECONDS = 60.0


@dataclass(frozen=True)
class LiveServer:
    """A running server: where to reach it, the environment it runs with, its database."""

    base_url: str
    env: dict[str, str]
    database_path: Path
    admin_token: str

    def url(self, path: str) -> str:
        return self.base_url + path

    def query(self, sql: str, *params: object) -> list[sqlite3.Row]:
        """Rows of a read-only query on the server's database (what the study stored)."""
        with sqlite3.connect(f"file:{self.database_path}?mode=ro", uri=True) as connection:
            connection.row_factory = sqlite3.Row
            return connection.execute(sql, params).fetchall()


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait_until_serving(process: subprocess.Popen[bytes], base_url: str, log: Path) -> None:
    deadline = time.monotonic() + SERVER_START_SECONDS
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"teachlab serve exited with {process.returncode}:\n{log.read_text()}")
        try:
            httpx.get(base_url + "/", timeout=1.0)
            return
        except httpx.TransportError:
            time.sleep(0.1)
    pytest.fail(
        f"teachlab serve did not answer within {SERVER_START_SECONDS} s:\n{log.read_text()}"
    )


@contextmanager
def serving(folder: Path, **settings: str) -> Iterator[LiveServer]:
    """``teachlab serve`` (migrations, then uvicorn) in a subprocess on a free loopback port,
    with a new SQLite database in ``folder``, a known admin token and ``settings`` (more
    ``TEACHLAB_*`` variables, e.g. the study file); stopped on exit."""
    database_path = folder / "study.db"
    port = _free_port()
    admin_token = secrets.token_urlsafe(32)
    env = {
        "TEACHLAB_DATABASE_URL": f"sqlite:///{database_path}",
        "TEACHLAB_ADMIN_TOKEN": admin_token,
        "TEACHLAB_HOST": "127.0.0.1",
        "TEACHLAB_PORT": str(port),
        "TEACHLAB_LOG_LEVEL": "warning",
        **settings,
    }
    # The server's settings come from env alone: drop any TEACHLAB_* of the developer's shell.
    inherited = {key: value for key, value in os.environ.items() if not key.startswith("TEACHLAB_")}
    log = folder / "server.log"
    with log.open("wb") as output:
        process = subprocess.Popen(
            [sys.executable, "-m", "app", "serve"],
            cwd=folder,
            env={**inherited, **env},
            stdout=output,
            stderr=subprocess.STDOUT,
        )
    base_url = f"http://127.0.0.1:{port}"
    try:
        _wait_until_serving(process, base_url, log)
        yield LiveServer(base_url, env, database_path, admin_token)
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


# A study day of a study file served by a browser test: a week's break takes 0.7 s.
TEST_DAY_SECONDS = 0.1


def with_short_days(study_file: Path, folder: Path, day_seconds: float = TEST_DAY_SECONDS) -> Path:
    """A copy of ``study_file`` in ``folder`` whose return visits' delays are in days of
    ``day_seconds`` (the server runs in another process: its clock cannot be set)."""

    def shortened(match: re.Match[str]) -> str:
        return f"{match.group(1)} = {float(match.group(2)) * day_seconds / 86400!r}"

    text = study_file.read_text(encoding="utf-8")
    text = re.sub(r"(?m)^(after_days|window_days)\s*=\s*([0-9.]+)", shortened, text)
    copy = folder / study_file.name
    copy.write_text(text, encoding="utf-8")
    return copy


@contextmanager
def serving_in_thread(folder: Path, app: Any) -> Iterator[LiveServer]:
    """``app`` (already on a migrated database in ``folder``) served by uvicorn in a thread of
    this process, so that a test can set its clock (``app.state.clock``) instead of waiting."""
    import threading

    import uvicorn

    port = _free_port()
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="on")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    base_url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + SERVER_START_SECONDS
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            pytest.fail("the in-process server did not start")
        time.sleep(0.05)
    token = app.state.settings.admin_token.get_secret_value()
    try:
        yield LiveServer(base_url, {}, folder / "study.db", token)
    finally:
        server.should_exit = True
        thread.join(timeout=10)


@contextmanager
def serving_study_in_thread(
    study_file: Path, folder: Path, clock: Any = None
) -> Iterator[LiveServer]:
    """The app of ``study_file`` on a new migrated SQLite database in ``folder``, served in a
    thread of this process (:func:`serving_in_thread`); ``clock``, when given, is what "now"
    is for it."""
    database_url = f"sqlite:///{folder / 'study.db'}"
    migrate_to_head(database_url)
    settings = Settings(
        database_url=database_url, study_file=study_file, admin_token=secrets.token_urlsafe(32)
    )
    app = create_app(settings)
    if clock is not None:
        app.state.clock = clock
    try:
        with serving_in_thread(folder, app) as live:
            yield live
    finally:
        app.state.engine.dispose()
