"""A live teachlab server and headless Chromium, for tests that drive the real pages.

``live_server`` runs ``teachlab serve`` (migrations, then uvicorn) in a subprocess on a
free loopback port, with a temporary SQLite database and a known admin token, once per
test session. ``browser`` is Debian's chromium driven by Playwright; ``page`` is a fresh
page in its own context (own cookies), so each test starts as a new visitor. Every page
opened through ``visitors`` is watched (page_watch.py): a console error or warning, an
uncaught script error or a failed request of the site fails the test, unless the test
names that request with ``@pytest.mark.expected_failure``. Screenshots go to
``test-artifacts/`` at the repository root, as JPEG: a full page's PNG costs Chromium four
times the CPU (0.4 s against 0.1 s), and the suite takes a few hundred.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from live_site import LiveServer, serving
from page_watch import PageWatch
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
LAPTOP: ViewportSize = {"width": 1280, "height": 800}
PHONE: ViewportSize = {"width": 390, "height": 844}


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving(tmp_path_factory.mktemp("live-server")) as server:
        yield server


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
def visitors(browser: Browser, request: pytest.FixtureRequest) -> Iterator[Callable[..., Page]]:
    """Opens pages, each in a fresh context (own cookies: a new visitor), of a given size.

    A console error or warning, an uncaught script error or a failed request on any of
    them fails the test, unless the test's ``expected_failure`` markers name it.
    """
    contexts: list[BrowserContext] = []
    watch = PageWatch(request.node)

    def open_page(viewport: ViewportSize = LAPTOP) -> Page:
        context = watch.watch(browser.new_context(viewport=viewport))
        contexts.append(context)
        return context.new_page()

    yield open_page
    # Judged before closing: closing cuts off what the pages still had under way (a poll).
    try:
        watch.check()
    finally:
        for context in contexts:
            context.close()


@pytest.fixture
def page(visitors: Callable[..., Page]) -> Page:
    """A laptop-sized page of a new visitor."""
    return visitors()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    ARTIFACTS_DIR.mkdir(exist_ok=True)
    return ARTIFACTS_DIR
