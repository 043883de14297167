"""In a real browser, the trial page stays far inside the events-and-drafts allowance.

The page saves the sliders only once a pause follows a move and logs the first slider
move of a trial once, so a participant who moves the sliders as fast as a keyboard allows
sends a handful of requests, and one who moves a step at every pause sends at most one
draft per pause (DRAFT_DELAY_MS). The server runs with its default limits.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from page_watch import PageWatch
from playwright.sync_api import Page, Response, expect, sync_playwright
from serving import ServerRun, serving_study

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
RAPID_PRESSES = 120
PAUSED_STEPS = 6
PAUSE_MS = 500  # just longer than the page's DRAFT_DELAY_MS (400)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerRun]:
    folder = tmp_path_factory.mktemp("event-volume-server")
    with serving_study(folder, TEACHLAB_ADMIN_TOKEN="volume-test-admin-token-0123456789") as run:
        yield run


@pytest.fixture
def page(request: pytest.FixtureRequest) -> Iterator[Page]:
    """A new visitor's page, watched for console problems and failed requests."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (apt-get install chromium)")
    watch = PageWatch(request.node)
    with sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield watch.watch(browser.new_context()).new_page()
        try:
            watch.check()
        finally:
            browser.close()


def test_moving_the_sliders_eagerly_sends_few_requests(page: Page, server: ServerRun) -> None:
    answers: list[Response] = []
    page.on(
        "response",
        lambda response: (
            answers.append(response) if "/api/participants/me/" in response.url else None
        ),
    )
    page.goto(server.base_url + "/")
    page.get_by_label("I have read the information above").check()
    page.get_by_role("button", name="Start the study").click()
    page.wait_for_url(server.base_url + "/instructions")
    page.goto(server.base_url + "/study")
    expect(page.locator("#q-1")).to_be_visible()

    page.focus("#q-1")
    for _ in range(RAPID_PRESSES):
        page.keyboard.press("ArrowUp")
    page.wait_for_timeout(1000)
    page.focus("#qd-2")
    for _ in range(PAUSED_STEPS):
        page.keyboard.press("ArrowDown")
        page.wait_for_timeout(PAUSE_MS)
    page.wait_for_timeout(1000)

    drafts = [a for a in answers if a.url.endswith("/me/draft")]
    events = [a for a in answers if a.url.endswith("/me/events")]
    assert all(answer.status == 204 for answer in drafts + events), [
        (answer.url, answer.status) for answer in drafts + events
    ]
    # One draft after the rapid presses, at most one per paused step (fewer if a loaded
    # machine runs a timer late and two steps fall in one pause).
    assert 1 <= len(drafts) <= 1 + PAUSED_STEPS
    slider_moves = [a for a in events if "slider_move" in (a.request.post_data or "")]
    assert len(slider_moves) == 1
