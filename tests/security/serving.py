"""Run a teachlab server in a subprocess on a free loopback port, with its output kept.

Shared by the log test here and the Dockerfile test: both need the real server process
(uvicorn's own logging, the console script, the migrations at start), not the ASGI app.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

# A bound on a start that failed, not a speed goal: a fresh image's first start compiles
# the kernels (tens of seconds of CPU) while the other tests share the two cores.
START_SECONDS = 180.0
STOP_SECONDS = 15.0


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def clean_environment(**settings: str) -> dict[str, str]:
    """The caller's environment without its TEACHLAB_* settings, plus ``settings``."""
    inherited = {key: value for key, value in os.environ.items() if not key.startswith("TEACHLAB_")}
    return {**inherited, **settings}


@dataclass(frozen=True)
class ServerRun:
    """A started server: its address and where its standard output and error go."""

    base_url: str
    stdout: Path
    stderr: Path

    def output(self) -> str:
        return self.stdout.read_text() + self.stderr.read_text()


def _wait_until_healthy(process: subprocess.Popen[bytes], run: ServerRun) -> None:
    deadline = time.monotonic() + START_SECONDS
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"the server exited with {process.returncode}:\n{run.output()}")
        try:
            if httpx.get(run.base_url + "/healthz", timeout=1.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    raise AssertionError(
        f"the server did not answer /healthz in {START_SECONDS} s:\n{run.output()}"
    )


@contextmanager
def running_server(
    command: Sequence[str], *, port: int, cwd: Path, env: Mapping[str, str], logs: Path
) -> Iterator[ServerRun]:
    """Start ``command`` (a server listening on ``port``), wait for ``/healthz``, stop it
    with SIGTERM on exit; its output goes to ``logs``/stdout.log and stderr.log."""
    logs.mkdir(parents=True, exist_ok=True)
    run = ServerRun(f"http://127.0.0.1:{port}", logs / "stdout.log", logs / "stderr.log")
    with run.stdout.open("wb") as stdout, run.stderr.open("wb") as stderr:
        process = subprocess.Popen(
            list(command), cwd=cwd, env=dict(env), stdout=stdout, stderr=stderr
        )
    try:
        _wait_until_healthy(process, run)
        yield run
    finally:
        process.terminate()
        try:
            process.wait(timeout=STOP_SECONDS)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@contextmanager
def serving_study(folder: Path, **settings: str) -> Iterator[ServerRun]:
    """``teachlab serve`` on a new SQLite file in ``folder``, with ``settings`` as well."""
    port = free_port()
    env = clean_environment(
        TEACHLAB_DATABASE_URL=f"sqlite:///{folder / 'study.db'}",
        TEACHLAB_PORT=str(port),
        TEACHLAB_LOG_LEVEL="warning",
        **settings,
    )
    command = [sys.executable, "-m", "app", "serve"]
    with running_server(command, port=port, cwd=folder, env=env, logs=folder / "logs") as run:
        yield run
