"""The pages of a study over two visits, as a participant meets them: the wait page's time
zone and the recruiter's code of session 1, the welcome back with the study's reminder of
the task, a finished participant's return link, and the contact on an error page.

The study (tests/return_study.py) has two phases, the second a week after the first; the
server runs in this process, so a test sets its clock a week on instead of waiting.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from zoneinfo import ZoneInfo

import httpx
import pytest
from axe_check import assert_no_violation
from conftest import LAPTOP, PHONE
from live_site import LiveServer, serving_study_in_thread
from page_watch import PageWatch
from playwright.sync_api import Browser, BrowserContext, Page, ViewportSize, expect
from return_study import SetClock, write_study
from study_client import ORDINARY

pytestmark = pytest.mark.browser

CONTACT = "teachlab@lab.example.org"
REFRESHER = (
    "You watch the movement, then choose two via points that show it best.",
    "The robot learns the movement from your via points alone.",
)
EXTRA = f'''refresher = """
{REFRESHER[0]}

{REFRESHER[1]}
"""

[consent]
contact = "{CONTACT}"

[completion]
completed = {{code = "DONE2027"}}

[completion.sessions]
1 = {{code = "P1DONE01"}}
'''
SESSION_1_LINK = "https://app.prolific.com/submissions/complete?cc=P1DONE01"
COMPLETED_LINK = "https://app.prolific.com/submissions/complete?cc=DONE2027"


@pytest.fixture(scope="module")
def clock() -> SetClock:
    return SetClock(datetime.now(UTC))


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, clock: SetClock) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("visit-pages")
    with serving_study_in_thread(write_study(folder, extra=EXTRA), folder, clock) as live:
        yield live


@pytest.fixture
def open_page(browser: Browser, request: pytest.FixtureRequest) -> Iterator[Callable[..., Page]]:
    """A page in a context of its own (a new browser), watched as the visitors fixture's."""
    watch = PageWatch(request.node)
    contexts: list[BrowserContext] = []

    def opened(time_zone: str = "Europe/Berlin", viewport: ViewportSize = LAPTOP) -> Page:
        context = watch.watch(browser.new_context(timezone_id=time_zone, viewport=viewport))
        contexts.append(context)
        return context.new_page()

    yield opened
    try:
        watch.check()
    finally:
        for context in contexts:
            context.close()


def _after_session_1(server: LiveServer) -> tuple[httpx.Client, dict]:
    """A participant who has ended session 1 (through the API), and their wait step."""
    api = httpx.Client(base_url=server.base_url, timeout=30.0)
    token = api.post("/api/participants", json={"consent": True}).json()["token"]
    api.headers["Authorization"] = f"Bearer {token}"
    submitted = api.post(
        "/api/participants/me/demonstrations", json={"phase": 1, "points": ORDINARY}
    )
    assert submitted.status_code == 201, submitted.text
    step = api.get("/api/participants/me").json()["step"]
    assert step["kind"] == "wait"
    return api, step


def test_the_wait_page_names_the_time_zone_of_its_dates(
    server: LiveServer, open_page: Callable[..., Page]
) -> None:
    api, step = _after_session_1(server)
    api.close()
    page = open_page(time_zone="Asia/Tokyo")
    page.goto(server.url(step["return_path"]))
    page.wait_for_url(server.url("/wait?from=return"))
    opens = datetime.fromisoformat(step["opens_at"]).astimezone(ZoneInfo("Asia/Tokyo"))
    first_date = page.locator("#wait-window time").first
    # Tokyo's time, and which zone it is in: not a bare "6:00 PM" read in any zone.
    expect(first_date).to_contain_text(f"{opens:%B} {opens.day}, {opens.year} at {opens:%-I:%M %p}")
    expect(first_date).to_contain_text("GMT+9")
    expect(page.locator("#time-zone-note")).to_have_text("Times are in your time zone, Asia/Tokyo.")
    assert_no_violation(page)


def test_session_1_gives_the_recruiters_code_and_link_of_its_own(
    server: LiveServer, open_page: Callable[..., Page]
) -> None:
    api, step = _after_session_1(server)
    api.close()
    page = open_page(viewport=PHONE)
    page.goto(server.url(step["return_path"]))
    page.wait_for_url(server.url("/wait?from=return"))
    expect(page.locator("#completion-code")).to_have_text("P1DONE01")
    link = page.get_by_role("link", name="Confirm session 1 where you were recruited")
    expect(link).to_have_attribute("href", SESSION_1_LINK)
    # The return link stays on the page: the recruiter's code does not replace it.
    expect(page.locator("#return-link")).to_have_text(server.url(step["return_path"]))
    expect(page.locator("#study-contact a")).to_have_attribute("href", f"mailto:{CONTACT}")
    # The long return link breaks on a phone instead of widening the page past its screen.
    assert page.evaluate("document.documentElement.scrollWidth") <= PHONE["width"]
    assert_no_violation(page)


def test_a_returning_participant_is_welcomed_back_with_the_reminder_of_the_task(
    server: LiveServer, open_page: Callable[..., Page], clock: SetClock
) -> None:
    api, step = _after_session_1(server)
    api.close()
    clock.advance(days=7, minutes=1)  # session 2 is open
    page = open_page(viewport=PHONE)
    page.goto(server.url(step["return_path"]))
    page.wait_for_url(server.url("/welcome"))
    expect(page.get_by_role("heading", level=1)).to_have_text("Welcome back!")
    expect(page.locator("#welcome-session")).to_have_text(
        "This is session 2 of 2. Everything you did before is saved."
    )
    expect(page.locator("#welcome-plan")).to_contain_text(
        "Phase 2 of 2: you teach the robot a movement."
    )
    expect(page.locator("#welcome-plan")).to_contain_text("This is the last session")
    expect(page.locator("#refresher p")).to_have_text(list(REFRESHER))
    assert_no_violation(page)
    # Opened again before the trial is touched, the study link still welcomes them back.
    page.goto(server.url("/"))
    page.wait_for_url(server.url("/welcome"))
    page.get_by_role("link", name="Continue with phase 2").click()
    page.wait_for_url(server.url("/study"))
    expect(page.get_by_role("button", name="Submit my via points")).to_be_visible()


def test_a_finished_participants_return_link_says_so_with_their_code(
    server: LiveServer, open_page: Callable[..., Page], clock: SetClock
) -> None:
    api, step = _after_session_1(server)
    clock.advance(days=7, minutes=1)
    assert api.get("/api/participants/me").json()["step"]["kind"] == "trial"  # back
    done = api.post("/api/participants/me/demonstrations", json={"phase": 2, "points": ORDINARY})
    assert done.status_code == 201, done.text
    code = api.get("/api/participants/me").json()["completion_code"]
    api.close()
    assert code
    page = open_page()
    page.goto(server.url(step["return_path"]))  # a week later, from the e-mail they kept
    expect(page.get_by_role("heading", level=1)).to_have_text("Thank you for teaching the robot!")
    expect(page.locator("#finished-note")).to_contain_text("You have already finished this study")
    expect(page.locator("#completion-code")).to_have_text(code)
    expect(page.get_by_role("link", name="Back to where you were recruited")).to_have_attribute(
        "href", COMPLETED_LINK
    )
    expect(page.locator("#study-contact")).to_contain_text(CONTACT)
    assert_no_violation(page)


@pytest.mark.expected_failure("GET", "/return/not-a-return-key", 404)
def test_a_return_link_that_opens_nothing_names_the_studys_contact(
    server: LiveServer, open_page: Callable[..., Page]
) -> None:
    page = open_page()
    page.goto(server.url("/return/not-a-return-key"))
    expect(page.get_by_role("heading", level=1)).to_have_text(
        "This return link does not open the study"
    )
    contact = page.locator("#study-contact")
    expect(contact).to_have_text(f"Questions about the study? Write to {CONTACT}.")
    expect(contact.get_by_role("link", name=CONTACT)).to_have_attribute("href", f"mailto:{CONTACT}")
    assert_no_violation(page)


@pytest.mark.expected_failure("GET", "/sudy", 404)  # the page's own status
@pytest.mark.parametrize("viewport", [LAPTOP, PHONE], ids=["laptop", "phone"])
def test_an_address_that_leads_nowhere_is_a_page_that_names_the_contact(
    server: LiveServer, open_page: Callable[..., Page], viewport: ViewportSize
) -> None:
    page = open_page(viewport=viewport)
    answer = page.goto(server.url("/sudy?PROLIFIC_PID=cut-short"))
    assert answer is not None and answer.status == 404
    expect(page.get_by_role("heading", level=1)).to_have_text("There is no page at this address")
    expect(page.locator("#study-contact")).to_have_text(
        f"Questions about the study? Write to {CONTACT}."
    )
    assert page.evaluate("document.documentElement.scrollWidth") <= viewport["width"]
    assert_no_violation(page)
    # The API and the scripts' files keep their JSON 404, for a browser too.
    for path in ("/api/participants/me/nothing", "/static/js/nothing.js"):
        assert httpx.get(server.url(path), headers={"Accept": "text/html"}).json() == {
            "detail": "Not Found"
        }


def test_the_page_of_one_who_declines_names_the_contact(
    server: LiveServer, open_page: Callable[..., Page]
) -> None:
    page = open_page()
    page.goto(server.url("/declined"))
    expect(page.get_by_role("heading", level=1)).to_have_text("You are not taking part")
    expect(page.locator("#study-contact")).to_have_text(
        f"Questions about the study? Write to {CONTACT}."
    )
