"""``teachlab migrate`` and ``teachlab serve``: one line and exit status 1 on user errors."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from sqlalchemy import inspect

from app.cli import main
from app.config import get_settings
from app.db import create_db_engine


@pytest.fixture
def environment(monkeypatch: pytest.MonkeyPatch):
    """Set TEACHLAB_* variables for one command (settings are cached per process)."""

    def set_env(**values: str) -> None:
        for key, value in values.items():
            monkeypatch.setenv(f"TEACHLAB_{key.upper()}", value)
        get_settings.cache_clear()

    yield set_env
    get_settings.cache_clear()


def test_migrate_creates_the_schema(tmp_path: Path, environment) -> None:
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    environment(database_url=url)

    assert main(["migrate"]) == 0

    engine = create_db_engine(url)
    try:
        assert "submission" in inspect(engine).get_table_names()
    finally:
        engine.dispose()


def test_an_unreachable_database_is_one_line(
    tmp_path: Path, environment, capsys: pytest.CaptureFixture[str]
) -> None:
    environment(database_url=f"sqlite:///{tmp_path / 'no' / 'such' / 'dir.db'}")
    assert main(["migrate"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("teachlab migrate: error: cannot migrate the database")
    assert err.count("\n") == 1 and "Traceback" not in err


def test_serve_refuses_a_bad_study_file_before_listening(
    tmp_path: Path, environment, capsys: pytest.CaptureFixture[str]
) -> None:
    study = tmp_path / "bad.toml"
    study.write_text("sigma = 0.1\nblock_size = 3\n", encoding="utf-8")
    environment(database_url=f"sqlite:///{tmp_path / 's.db'}", study_file=str(study))

    assert main(["serve", "--port", "8123"]) == 1

    err = capsys.readouterr().err
    assert err.startswith("teachlab serve: error:") and "line 2: block_size" in err
    assert err.count("\n") == 1


def test_serve_rejects_a_bad_port(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["serve", "--port", "70000"])
    assert exit_.value.code == 2
    assert "65535" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.slow
@pytest.mark.process
def test_serve_migrates_then_answers_on_the_port(tmp_path: Path) -> None:
    port = _free_port()
    env = {**os.environ, "TEACHLAB_DATABASE_URL": f"sqlite:///{tmp_path / 'live.db'}"}
    server = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                response = httpx.post(
                    f"http://127.0.0.1:{port}/api/participants", json={"consent": True}
                )
                break
            except httpx.TransportError:
                assert server.poll() is None, server.stderr.read().decode()
                assert time.monotonic() < deadline, "the server did not start"
                time.sleep(0.25)
        assert response.status_code == 201 and response.json()["phase"] == 1
    finally:
        server.terminate()
        server.wait(timeout=30)


def test_serve_logs_teachlabs_lines_in_the_server_only(
    tmp_path: Path, environment, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The configuration goes to uvicorn, which applies it in the server; building the
    # command must leave this process's logging alone (a test's caplog still sees app.*).
    import logging

    import uvicorn

    environment(database_url=f"sqlite:///{tmp_path / 'served.db'}", admin_token="x" * 40)
    given: dict[str, object] = {}
    monkeypatch.setattr(uvicorn, "run", lambda app, **options: given.update(options))
    before = (logging.getLogger("app").handlers[:], logging.getLogger("app").propagate)

    assert main(["serve", "--port", "8765"]) == 0

    assert (logging.getLogger("app").handlers, logging.getLogger("app").propagate) == before
    config = given["log_config"]
    assert isinstance(config, dict)
    assert config["loggers"]["app"]["handlers"] == ["teachlab"]
    assert config["handlers"]["teachlab"]["stream"] == "ext://sys.stderr"
    assert "uvicorn.access" in config["loggers"]  # uvicorn's own lines are kept
    assert config["loggers"]["app"]["level"] == logging.INFO
    assert config["loggers"]["app"]["propagate"] is False  # not twice through the root
