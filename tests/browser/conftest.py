"""A live teachlab server and headless Chromium, for tests that drive the real pages.

``live_server`` runs ``teachlab serve`` (migrations, then uvicorn) in a subprocess on a
free loopback port, with a temporary SQLite database and a known admin token, once per
test session. ``browser`` is Debian's chromium driven by Playwright; ``page`` is a fresh
page in its own context (own cookies), so each test starts as a new visitor. Screenshots
go to ``test-artifacts/`` at the repository root.
"""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from live_site import LiveServer
from playwright.sync_api import (
    Browser,
    BrowserContext,
    Page,
    Playwright,
    ViewportSize,
    sync_playwright,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS_DIR = REPO_ROOT / "test-artifacts"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
SERVER_START_SECONDS = 60.0
LAPTOP: ViewportSize = {"width": 1280, "height": 800}
PHONE: ViewportSize = {"width": 390, "height": 844}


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


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("live-server")
    database_path = folder / "study.db"
    port = _free_port()
    admin_token = secrets.token_urlsafe(32)
    env = {
        "TEACHLAB_DATABASE_URL": f"sqlite:///{database_path}",
        "TEACHLAB_ADMIN_TOKEN": admin_token,
        "TEACHLAB_HOST": "127.0.0.1",
        "TEACHLAB_PORT": str(port),
        "TEACHLAB_LOG_LEVEL": "warning",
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


# Module scope: Playwright's sync API keeps an event loop running in the main thread while
# it is open, which would break later tests that call asyncio.run or start Playwright again.
@pytest.fixture(scope="module")
def playwright() -> Iterator[Playwright]:
    with sync_playwright() as driver:
        yield driver


@pytest.fixture(scope="module")
def browser(playwright: Playwright) -> Iterator[Browser]:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (apt-get install chromium)")
    launched = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
    yield launched
    launched.close()


@pytest.fixture
def visitors(browser: Browser) -> Iterator[Callable[..., Page]]:
    """Opens pages, each in a fresh context (own cookies: a new visitor), of a given size.

    An uncaught script error on any of them fails the test.
    """
    contexts: list[BrowserContext] = []
    script_errors: list[str] = []

    def open_page(viewport: ViewportSize = LAPTOP) -> Page:
        context = browser.new_context(viewport=viewport)
        contexts.append(context)
        new_page = context.new_page()
        new_page.on("pageerror", lambda error: script_errors.append(str(error)))
        return new_page

    yield open_page
    for context in contexts:
        context.close()
    assert not script_errors, f"uncaught script errors: {script_errors}"


@pytest.fixture
def page(visitors: Callable[..., Page]) -> Page:
    """A laptop-sized page of a new visitor."""
    return visitors()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    ARTIFACTS_DIR.mkdir(exist_ok=True)
    return ARTIFACTS_DIR
