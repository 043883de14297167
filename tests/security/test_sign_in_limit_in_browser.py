"""In a real browser, a sign-in form beyond the allowance shows the form and the wait.

Chromium's own Accept header is what tells the server the request is a browser's: the
limited form post must come back as the sign-in page (429, the message in the alert),
not as JSON text. The server runs with an allowance of two attempts a minute, on its own,
so that the other browser tests' sign-ins are not limited.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from page_watch import PageWatch
from playwright.sync_api import Page, expect, sync_playwright
from serving import ServerRun, serving_study

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
ADMIN_TOKEN = "limit-test-admin-token-0123456789abcdef"
ALLOWANCE = 2


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerRun]:
    folder = tmp_path_factory.mktemp("sign-in-limit-server")
    with serving_study(
        folder,
        TEACHLAB_ADMIN_TOKEN=ADMIN_TOKEN,
        TEACHLAB_SIGN_IN_ATTEMPTS_PER_MINUTE=str(ALLOWANCE),
    ) as run:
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


def _submit(page: Page, token: str) -> int:
    """Fill in and send the sign-in form; the status of the page it leads to."""
    page.fill("#token", token)
    with page.expect_navigation() as navigation:
        page.click("button[type=submit]")
    return navigation.value.status


# Wrong tokens up to the allowance, then the right one too late: both refused on purpose.
@pytest.mark.expected_failure("POST", "/admin/login", 401)
@pytest.mark.expected_failure("POST", "/admin/login", 429)
def test_a_limited_sign_in_shows_the_form_and_how_long_to_wait(
    page: Page, server: ServerRun
) -> None:
    page.goto(server.base_url + "/admin/login?next=/admin/analysis")
    for attempt in range(ALLOWANCE):
        assert _submit(page, f"guess-{attempt}") == 401
        expect(page.get_by_role("alert")).to_contain_text("not right")
    assert _submit(page, ADMIN_TOKEN) == 429
    alert = page.get_by_role("alert")
    expect(alert).to_contain_text(re.compile(r"Too many sign-in attempts .* try again in \d+ s\."))
    # The form is there to try again later, still leading where the experimenter was going.
    expect(page.get_by_role("heading", name="Experimenter sign-in")).to_be_visible()
    expect(page.locator("input[name=next]")).to_have_value("/admin/analysis")
    assert page.context.cookies() == []  # not signed in, even with the right token
