"""``teachlab serve`` in a subprocess on loopback, for load runs and fault tests.

The server gets its settings from the environment alone (any ``TEACHLAB_*`` of the
caller's shell is dropped) and runs in its own process group, so that :meth:`kill` takes
down uvicorn's supervisor and every worker at once, as a power cut or the kernel's
out-of-memory killer would.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import TracebackType

import httpx

START_SECONDS = 90.0
STOP_SECONDS = 15.0


class ServerError(RuntimeError):
    """The server did not come up; the message carries the end of its log."""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class LiveServer:
    """A ``teachlab serve`` process on ``127.0.0.1`` that can be started, killed, restarted.

    Parameters
    ----------
    database_url : str
        TEACHLAB_DATABASE_URL of the server.
    work_dir : Path
        Its working directory; the log goes to ``server.log`` there.
    workers : int, default 1
        ``teachlab serve --workers``.
    env : dict, optional
        More ``TEACHLAB_*`` settings.
    """

    def __init__(
        self,
        database_url: str,
        work_dir: Path,
        *,
        workers: int = 1,
        env: dict[str, str] | None = None,
    ) -> None:
        self.port = free_port()
        self.base_url = f"http://127.0.0.1:{self.port}"
        self.work_dir = work_dir
        self.log_path = work_dir / "server.log"
        self.workers = workers
        self.env = {
            "TEACHLAB_DATABASE_URL": database_url,
            "TEACHLAB_HOST": "127.0.0.1",
            "TEACHLAB_PORT": str(self.port),
            "TEACHLAB_LOG_LEVEL": "warning",
            **(env or {}),
        }
        self._process: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        """Start the server and return once ``/healthz`` answers 200."""
        inherited = {k: v for k, v in os.environ.items() if not k.startswith("TEACHLAB_")}
        with self.log_path.open("ab") as log:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "app", "serve", "--workers", str(self.workers)],
                cwd=self.work_dir,
                env={**inherited, **self.env},
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        self._wait_until_healthy()

    def _wait_until_healthy(self) -> None:
        assert self._process is not None
        deadline = time.monotonic() + START_SECONDS
        while time.monotonic() < deadline:
            if self._process.poll() is not None:
                raise ServerError(
                    f"teachlab serve exited with {self._process.returncode}: {self.log_tail()}"
                )
            try:
                if httpx.get(f"{self.base_url}/healthz", timeout=2.0).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        self.kill()
        raise ServerError(
            f"teachlab serve was not healthy within {START_SECONDS} s: {self.log_tail()}"
        )

    def log_tail(self, lines: int = 20) -> str:
        if not self.log_path.exists():
            return "(no log)"
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    def kill(self) -> None:
        """SIGKILL to the server's whole process group: no shutdown, no last commit."""
        if self._process is None:
            return
        with contextlib.suppress(ProcessLookupError):  # it may have died on its own
            os.killpg(self._process.pid, signal.SIGKILL)
        self._process.wait()
        self._process = None

    def stop(self) -> None:
        """SIGTERM (uvicorn's graceful shutdown), then SIGKILL if it does not end in time."""
        if self._process is None:
            return
        try:
            os.killpg(self._process.pid, signal.SIGTERM)
            self._process.wait(timeout=STOP_SECONDS)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            self.kill()
            return
        self._process = None

    @property
    def pid(self) -> int | None:
        """The server's process id, which is also its process group's; None when stopped."""
        return None if self._process is None else self._process.pid

    def __enter__(self) -> LiveServer:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.stop()
