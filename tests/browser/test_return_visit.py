"""A return visit in the browser: the wait page, its calendar file, an early return, the return.

The study (tests/return_study.py) has two phases, the second a week after the first. The
server runs in this process, so the test sets its clock a week on instead of waiting. The
browser runs in Tokyo's time zone, so the page must show the window in Tokyo's time, not the
server's UTC.
"""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime
from zoneinfo import ZoneInfo

import httpx
import pytest
from live_site import LiveServer, serving_study_in_thread
from page_watch import PageWatch
from playwright.sync_api import Browser, expect
from return_study import SetClock, write_study
from study_client import ORDINARY

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

TOKYO = "Asia/Tokyo"


@pytest.fixture(scope="module")
def clock() -> SetClock:
    return SetClock(datetime.now(UTC))


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, clock: SetClock) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("return-site")
    with serving_study_in_thread(write_study(folder), folder, clock) as live:
        yield live


def test_the_wait_page_the_calendar_an_early_return_and_the_return(
    server: LiveServer, browser: Browser, request: pytest.FixtureRequest, clock: SetClock
) -> None:
    # As the visitors fixture does, in Tokyo: any console error or failed request fails it.
    watch = PageWatch(request.node)
    with httpx.Client(base_url=server.base_url, timeout=30.0) as api:
        token = api.post("/api/participants", json={"consent": True}).json()["token"]
        api.headers["Authorization"] = f"Bearer {token}"
        submitted = api.post(
            "/api/participants/me/demonstrations", json={"phase": 1, "points": ORDINARY}
        )
        assert submitted.status_code == 201, submitted.text
        step = api.get("/api/participants/me").json()["step"]
    opens_at = datetime.fromisoformat(step["opens_at"])

    context = watch.watch(
        browser.new_context(timezone_id=TOKYO, locale="en-GB", accept_downloads=True)
    )
    context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    page = context.new_page()
    page.goto(server.url("/study"))  # sent on to where they are
    page.wait_for_url(server.url("/wait"))
    expect(page.get_by_role("heading", level=1)).to_have_text("Session 2 of 2 comes later")
    opens_in_tokyo = opens_at.astimezone(ZoneInfo(TOKYO))
    first_date = page.locator("#wait-window time").first
    tokyo = opens_in_tokyo
    expect(first_date).to_contain_text(
        f"{tokyo:%B} {tokyo.day}, {tokyo.year} at {tokyo:%-I:%M %p}"  # not 05:.. UTC
    )
    expect(first_date).not_to_contain_text("UTC")
    link = page.locator("#return-link")
    assert link.inner_text() == server.url(step["return_path"])

    with page.expect_download() as download:
        page.get_by_role("link", name="Add to my calendar (.ics)").click()
    calendar = download.value.path().read_text()
    assert (
        calendar.startswith("BEGIN:VCALENDAR") and f"DTSTART:{opens_at:%Y%m%dT%H%M%SZ}" in calendar
    )

    # Another browser, before the session opens: the return link signs in and shows the date.
    other = watch.watch(browser.new_context(timezone_id=TOKYO))
    returning = other.new_page()
    returning.goto(server.url(step["return_path"]))
    returning.wait_for_url(server.url("/wait?from=return"))
    expect(returning.locator(".lead")).to_have_text(
        "You are early: the next session has not opened yet."
    )

    clock.advance(days=7, minutes=1)  # in the window
    returning.reload()
    returning.wait_for_url(server.url("/welcome"))  # welcomed back, then on to the trial
    returning.get_by_role("link", name="Continue with phase 2").click()
    returning.wait_for_url(server.url("/study"))
    expect(returning.get_by_role("button", name="Submit my via points")).to_be_visible()
    try:
        watch.check()
    finally:
        other.close()
        context.close()
