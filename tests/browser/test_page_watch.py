"""The watch of the browser tests sees what it is there to see (tests/page_watch.py).

A page of the live site is made to do each thing the watch must catch: log an error and a
warning, throw, ask for a page that does not exist and lose a request; the watch reports
each. A failure a test expects is not reported, and one that never comes is.
"""

from __future__ import annotations

import pytest
from live_site import LiveServer
from page_watch import PageWatch
from playwright.sync_api import Browser, Route

pytestmark = pytest.mark.browser


def _cut_off(route: Route) -> None:
    route.abort("connectionreset")


def _problems_of_a_bad_page(
    browser: Browser, server: LiveServer, request: pytest.FixtureRequest
) -> list[str]:
    watch = PageWatch(request.node)
    context = watch.watch(browser.new_context())
    try:
        page = context.new_page()
        page.route("**/api/skills/S1/trajectory*", _cut_off)
        page.goto(server.url("/"))
        page.evaluate(
            """async () => {
              console.error("something broke");
              console.warn("something is odd");
              await fetch("/no-such-page");
              await fetch("/api/skills/S1/trajectory?fps=60").catch(() => {});
              setTimeout(() => { throw new Error("uncaught"); }, 0);
            }"""
        )
        page.wait_for_timeout(200)  # the thrown error arrives after evaluate returns
        return watch.report()
    finally:
        context.close()


def test_the_watch_reports_console_errors_script_errors_and_failed_requests(
    browser: Browser, live_server: LiveServer, request: pytest.FixtureRequest
) -> None:
    problems = "\n".join(_problems_of_a_bad_page(browser, live_server, request))
    assert "console error: something broke" in problems
    assert "console warning: something is odd" in problems
    assert "uncaught script error: uncaught" in problems
    assert f"HTTP 404: GET {live_server.url('/no-such-page')}" in problems
    assert "request failed: GET" in problems and "net::ERR_CONNECTION_RESET" in problems


@pytest.mark.expected_failure("GET", "/no-such-page", 404)
@pytest.mark.expected_failure("GET", "/api/participants/me", 401)
def test_an_expected_failure_is_allowed_and_its_absence_reported(
    browser: Browser, live_server: LiveServer, request: pytest.FixtureRequest
) -> None:
    problems = _problems_of_a_bad_page(browser, live_server, request)
    assert not any("/no-such-page" in problem for problem in problems), problems
    assert "expected, but did not happen: GET /api/participants/me -> 401" in problems
