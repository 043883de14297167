"""A return visit in the browser: the wait page, its calendar file, an early return, the return.

The study (tests/return_study.py) has two phases, the second a week after the first. The
server runs in this process, so the test sets its clock a week on instead of waiting. The
browser runs in Tokyo's time zone, so the page must show the window in Tokyo's time, not the
server's UTC.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from typing import Any
from zoneinfo import ZoneInfo

import httpx
import pytest
from live_site import LiveServer, serving_study_in_thread
from page_watch import PageWatch
from playwright.sync_api import Browser, Page, ViewportSize, expect
from return_study import SetClock, write_study
from study_client import ORDINARY

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

TOKYO = "Asia/Tokyo"
PHONE: ViewportSize = {"width": 390, "height": 844}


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


def _waiting_participant(server: LiveServer, external_id: str | None = None) -> dict[str, Any]:
    """A participant who has ended session 1 (through the API): their token and step."""
    with httpx.Client(base_url=server.base_url, timeout=30.0) as api:
        consent = {"consent": True, "external_id": external_id}
        token = api.post("/api/participants", json=consent).json()["token"]
        api.headers["Authorization"] = f"Bearer {token}"
        submitted = api.post(
            "/api/participants/me/demonstrations", json={"phase": 1, "points": ORDINARY}
        )
        assert submitted.status_code == 201, submitted.text
        step = api.get("/api/participants/me").json()["step"]
    return {"token": token, "return_path": step["return_path"]}


def _participants(server: LiveServer) -> int:
    return int(server.query("SELECT count(*) FROM participant")[0][0])


def _signed_in(page: Page, server: LiveServer, token: str) -> Page:
    page.context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    return page


# The first browser is signed out by the second: its next request of the API (the event of
# the participant coming back to the page) is 401, and the study link it is sent to refuses
# it a consent (409) with the page that says where the study went.
@pytest.mark.expected_failure("POST", "/api/participants/me/events", 401)
@pytest.mark.expected_failure("GET", "/", 409)
def test_a_return_link_opened_in_another_browser_moves_the_study_there(
    server: LiveServer, visitors: Callable[..., Page], clock: SetClock
) -> None:
    waiting = _waiting_participant(server)
    enrolled = _participants(server)
    first = _signed_in(visitors(), server, waiting["token"])
    first.goto(server.url("/wait"))
    expect(first.get_by_role("heading", level=1)).to_have_text("Session 2 of 2 comes later")

    second = visitors(PHONE)
    second.goto(server.url(waiting["return_path"]))
    second.wait_for_url(server.url("/wait?from=return"))

    # The participant looks at the first browser again: it says where the study went on,
    # and offers no consent to start it a second time.
    first.evaluate("document.dispatchEvent(new Event('visibilitychange'))")
    first.wait_for_url(server.url("/"))
    heading = first.get_by_role("heading", level=1)
    expect(heading).to_have_text("The study continues in another browser")
    expect(first.locator("main")).to_contain_text("open your return link here")
    expect(first.get_by_role("checkbox")).to_have_count(0)
    expect(first.get_by_role("button", name="Start the study")).to_have_count(0)
    first.goto(server.url("/wait"))  # a reload of its old page says the same
    expect(heading).to_have_text("The study continues in another browser")
    # Nor can a consent page this browser had open before enrol the person again.
    refused = first.request.post(
        server.url("/api/participants"), data={"consent": True, "external_id": None}
    )
    assert refused.status == 409 and "another browser" in refused.json()["detail"]
    assert _participants(server) == enrolled

    clock.advance(days=7, minutes=1)  # the study goes on in the second browser
    second.reload()
    second.wait_for_url(server.url("/welcome"))
    expect(second.get_by_role("link", name="Continue with phase 2")).to_be_visible()


# The second browser's consent is refused (409), and so is the study link it reloads.
@pytest.mark.expected_failure("POST", "/api/participants", 409)
@pytest.mark.expected_failure("GET", "/", 409)
def test_a_second_consent_with_the_same_recruiter_id_is_refused_with_where_to_go_on(
    server: LiveServer, visitors: Callable[..., Page]
) -> None:
    link = server.url("/?PROLIFIC_PID=pid-twice&STUDY_ID=s1")
    # The same person opens the study link in two browsers, and consents in one first.
    late = visitors(PHONE)
    late.goto(link)
    first = visitors()
    first.goto(link)
    first.get_by_role("checkbox").check()
    first.get_by_role("button", name="Start the study").click()
    first.wait_for_url(server.url("/instructions"))
    enrolled = _participants(server)

    late.get_by_role("checkbox").check()
    late.get_by_role("button", name="Start the study").click()
    heading = late.get_by_role("heading", level=1)
    expect(heading).to_have_text("You have already started this study")
    expect(late.locator("main")).to_contain_text("pid-twice")
    expect(late.locator("main")).to_contain_text("continue in the browser where you started")
    expect(late.get_by_role("button", name="Start the study")).to_have_count(0)
    assert _participants(server) == enrolled

    # Once session 1 is over the study link offers the next session in this browser (the
    # recruiter id is the return link's key too).
    first.goto(server.url("/study"))
    submitted = first.request.post(
        server.url("/api/participants/me/demonstrations"), data={"phase": 1, "points": ORDINARY}
    )
    assert submitted.status == 201, submitted.text()
    first.goto(server.url("/wait"))
    late.goto(link)
    expect(heading).to_have_text("You have already started this study")
    late.get_by_role("link", name="Continue the study").click()
    late.wait_for_url(server.url("/wait?from=return"))
    expect(late.get_by_role("heading", level=1)).to_have_text("Session 2 of 2 comes later")
    first.reload()
    expect(first.get_by_role("heading", level=1)).to_have_text(
        "The study continues in another browser"
    )
    assert _participants(server) == enrolled
