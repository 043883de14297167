"""In a real browser, the pages run under the Content-Security-Policy without a violation.

Chromium reports everything the policy blocks as a ``securitypolicyviolation`` event; a
script installed before each page records them. Each page of the participant and of the
experimenter, and the API docs (Swagger UI), is opened and given time to run its scripts
(drawing, polling); none may report a violation. A blocked inline script, injected on
purpose, shows the recorder works. Every page is also watched for console errors and
warnings and failed requests (tests/page_watch.py), Swagger UI's too.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
from page_watch import PageWatch
from playwright.sync_api import Page, expect, sync_playwright
from serving import ServerRun, serving_study

from app.routes.api import PARTICIPANT_COOKIE
from app.services.admin_auth import ADMIN_COOKIE, AdminToken

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM = "/usr/bin/chromium"
ADMIN_TOKEN = "csp-test-admin-token-0123456789abcdef"
RECORD_VIOLATIONS = """
window.__violations = [];
document.addEventListener("securitypolicyviolation", (event) => {
  window.__violations.push(`${event.violatedDirective} blocked ${event.blockedURI || "inline"}`);
});
"""
PAGES = ["/", "/instructions", "/study", "/admin", "/admin/analysis"]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerRun]:
    folder = tmp_path_factory.mktemp("csp-server")
    with serving_study(folder, TEACHLAB_ADMIN_TOKEN=ADMIN_TOKEN) as run:
        yield run


def _cookie(server: ServerRun, name: str, value: str) -> dict[str, str]:
    return {
        "name": name,
        "value": value,
        "domain": urlsplit(server.base_url).hostname or "",
        "path": "/",
    }


@pytest.fixture
def page(server: ServerRun, request: pytest.FixtureRequest) -> Iterator[Page]:
    """A page of the experimenter's signed-in browser (violations recorded, console and
    requests watched)."""
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (apt-get install chromium)")
    session = AdminToken(ADMIN_TOKEN, "environment").issue_session()
    watch = PageWatch(request.node)
    with sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        context = watch.watch(browser.new_context())
        context.add_cookies([_cookie(server, ADMIN_COOKIE, session)])
        context.add_init_script(RECORD_VIOLATIONS)
        yield context.new_page()
        try:
            watch.check()
        finally:
            browser.close()


def _violations(page: Page) -> list[str]:
    page.wait_for_timeout(1500)  # the page's scripts draw, animate and poll meanwhile
    return page.evaluate("window.__violations")


def test_every_page_runs_without_a_policy_violation(page: Page, server: ServerRun) -> None:
    for path in PAGES:
        if path == "/instructions":  # from here on, as a participant who has consented
            enrolled = httpx.post(server.base_url + "/api/participants", json={"consent": True})
            token = enrolled.json()["token"]
            page.context.add_cookies([_cookie(server, PARTICIPANT_COOKIE, token)])
        answer = page.goto(server.base_url + path)
        assert answer is not None and answer.status == 200, path
        assert urlsplit(page.url).path == path, (path, page.url)  # not sent elsewhere
        assert _violations(page) == [], path


@pytest.mark.expected_console("error", "violates the following Content Security Policy")
def test_the_recorder_sees_what_the_policy_blocks(page: Page, server: ServerRun) -> None:
    page.goto(server.base_url + "/")
    page.evaluate(
        "() => { const s = document.createElement('script');"
        " s.textContent = 'window.ran = true'; document.body.append(s); }"
    )
    assert page.evaluate("window.ran === undefined")
    assert any(v.startswith("script-src") for v in _violations(page))


def test_the_api_docs_render_and_work_under_the_policy(page: Page, server: ServerRun) -> None:
    console: list[str] = []
    page.on("console", lambda message: console.append(f"{message.type}: {message.text}"))
    requested: list[str] = []
    page.on("request", lambda request: requested.append(request.url))
    answer = page.goto(server.base_url + "/docs")
    assert answer is not None and answer.status == 200
    # Every operation of the schema is listed (Swagger UI 4 could not even read it: it
    # says "Unable to render this definition" for OpenAPI 3.1).
    schema = httpx.get(server.base_url + "/openapi.json").json()
    operations = sum(len(item) for item in schema["paths"].values())
    expect(page.get_by_text("/api/participants", exact=True).first).to_be_visible()
    expect(page.locator(".opblock")).to_have_count(operations)
    # "Try it out" sends the request from the page (connect-src 'self').
    health = page.locator(".opblock", has=page.locator('[data-path="/healthz"]'))
    health.locator(".opblock-summary").click()
    health.get_by_role("button", name="Try it out").click()
    health.get_by_role("button", name="Execute").click()
    expect(health.locator(".live-responses-table tbody .response-col_status")).to_have_text("200")
    assert _violations(page) == []
    assert [line for line in console if "Content Security Policy" in line] == []
    own = urlsplit(server.base_url).netloc
    assert {urlsplit(url).netloc for url in requested} == {own}, requested
