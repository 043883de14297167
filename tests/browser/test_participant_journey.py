"""One participant of each group takes part in the study in a real browser.

They go through consent, the instructions and all six phases, moving the sliders with the
keyboard and the mouse, as issue 3 describes. What is checked comes from SPEC section 4
and the issue: the score button exists only in the target group's P3 and shows
100 |det Phibar| of the points on the sliders; no other trial mentions a score anywhere
(page, scripts, data); a reload or a second tab finds the same phase and sliders; a
submission whose answer is lost is retried safely; and the database holds exactly the
points on the sliders, in radians. Each page is saved as a screenshot in test-artifacts/.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import pytest
from live_site import LiveServer
from playwright.sync_api import Page, Route, ViewportSize, expect

from app.teaching import teaching_score

pytestmark = pytest.mark.browser

PHASES = 6
V_MAX = 5.0
# Permuted blocks of 4 hold two of each group, so a run of one group is at most 4 long.
MAX_ENROLMENTS = 5
LAPTOP: ViewportSize = {"width": 1280, "height": 800}
PHONE: ViewportSize = {"width": 390, "height": 844}
SAVE_TIMEOUT_SECONDS = 5.0
PAGES = {"/", "/instructions", "/study", "/done"}
# The policy issue 6 will serve: only the site's own files, nothing inline.
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self'; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
)

# Per phase: (angle of point 1, set by keyboard [deg]; where to click velocity 1 and angle 2
# (fraction of the slider's width); velocity of point 2, set by keyboard [rad/s]).
MOVES = {
    1: (90, 0.85, 0.25, 2.0),
    2: (-60, 0.30, 0.70, -1.5),
    3: (45, 0.90, 0.20, 4.0),
    4: (120, 0.40, 0.60, -3.0),
    5: (-90, 0.75, 0.35, 1.0),
    6: (30, 0.15, 0.80, -4.5),
}
# Keyboard steps of a range input: an arrow moves one step, Page Up/Down a tenth of the range.
ANGLE_STEP, ANGLE_PAGE = 1.0, 36.0
VELOCITY_STEP, VELOCITY_PAGE = 0.1, 1.0


def is_guided(group: str, phase: int) -> bool:
    """SPEC section 4: only the target group, only in P3."""
    return group == "target" and phase == 3


def radians(degrees: float) -> float:
    # The pages' conversion, so that the stored value can be compared exactly.
    return degrees / 180 * math.pi


def slider_points(page: Page) -> list[tuple[float, float]]:
    """The via points the sliders show, in the API's units (radians, rad/s)."""
    return [
        (radians(float(page.input_value(f"#q-{i}"))), float(page.input_value(f"#qd-{i}")))
        for i in (1, 2)
    ]


def press(page: Page, selector: str, key: str, times: int) -> None:
    page.focus(selector)
    for _ in range(times):
        page.keyboard.press(key)


def key_to(page: Page, selector: str, target: float, step: float, page_step: float) -> None:
    """Move a slider to ``target`` with Page Up/Down, then the arrow keys, as a person would."""
    distance = target - float(page.input_value(selector))
    pages, rest = divmod(abs(distance), page_step)
    direction = "Up" if distance > 0 else "Down"
    press(page, selector, f"Page{direction}", int(pages))
    press(page, selector, f"Arrow{direction}", round(rest / step))
    assert float(page.input_value(selector)) == pytest.approx(target)


def click_slider(page: Page, selector: str, fraction: float) -> None:
    box = page.locator(selector).bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)


def shoot(page: Page, folder: Path, name: str) -> None:
    page.screenshot(path=folder / f"{name}.jpg", full_page=True)


def wait_for_saved_draft(
    page: Page, server: LiveServer, participant_id: int, points: list[tuple[float, float]]
) -> None:
    """Wait until the server holds the sliders' values (they are saved shortly after a move)."""
    deadline = time.monotonic() + SAVE_TIMEOUT_SECONDS
    saved = None
    while time.monotonic() < deadline:
        rows = server.query("SELECT points FROM draft WHERE participant_id = ?", participant_id)
        saved = [tuple(point) for point in json.loads(rows[0]["points"])] if rows else None
        if saved == points:
            return
        # Waiting in the page lets Playwright serve the routes meanwhile (time.sleep would not).
        page.wait_for_timeout(50)
    pytest.fail(f"the sliders {points} were not saved; the server holds {saved}")


def enforce_content_security_policy(page: Page) -> list[str]:
    """Serve every page of the visitor's browser with CONTENT_SECURITY_POLICY.

    The list returned fills with the browser's reports of anything the policy blocked
    (an inline script, handler or style attribute).
    """
    violations: list[str] = []
    page.on(
        "console",
        lambda message: (
            violations.append(message.text) if "Content Security Policy" in message.text else None
        ),
    )

    def add_policy(route: Route) -> None:
        response = route.fetch(max_redirects=0)
        if 300 <= response.status < 400:
            route.continue_()  # the browser follows the redirect itself
            return
        headers = {**response.headers, "content-security-policy": CONTENT_SECURITY_POLICY}
        route.fulfill(response=response, headers=headers)

    # Only the pages: routing every script and API call through here would slow them down.
    page.context.route(lambda url: urlsplit(url).path in PAGES, add_policy)
    return violations


# --- consent and instructions ---------------------------------------------------------------


def consent(page: Page, server: LiveServer, external_id: str, folder: Path) -> tuple[int, str]:
    """Give consent (after trying without); the participant's (id, group)."""
    page.goto(server.url(f"/?PROLIFIC_PID={external_id}&STUDY_ID=browser&SESSION_ID=s1"))
    expect(page.get_by_role("heading", name="Teach a robot a movement")).to_be_visible()
    expect(page.get_by_text(external_id)).to_be_visible()
    shoot(page, folder, "01-consent")

    page.get_by_role("button", name="Start the study").click()
    expect(page.locator("#consent-error")).to_contain_text("tick the box")
    shoot(page, folder, "02-consent-refused")
    assert page.url.startswith(server.url("/?"))
    assert not server.query("SELECT id FROM participant WHERE external_id = ?", external_id)

    page.get_by_label("I have read the information above").focus()
    page.keyboard.press("Space")
    page.keyboard.press("Tab")
    page.keyboard.press("Enter")
    page.wait_for_url(server.url("/instructions"))
    (row,) = server.query(
        'SELECT id, "group", recruiter_params FROM participant WHERE external_id = ?',
        external_id,
    )
    assert json.loads(row["recruiter_params"]) == {"STUDY_ID": "browser", "SESSION_ID": "s1"}
    return row["id"], row["group"]


def enrol_into(
    group: str,
    visitors: Callable[..., Page],
    server: LiveServer,
    viewport: ViewportSize,
    folder: Path,
) -> tuple[Page, int, list[str]]:
    """A new participant of ``group``: new visitors consent until one is assigned to it.

    Also the list of what the content security policy blocked in their browser.
    """
    for attempt in range(MAX_ENROLMENTS):
        page = visitors(viewport)
        blocked = enforce_content_security_policy(page)
        participant_id, assigned = consent(page, server, f"browser-{group}-{attempt}", folder)
        if assigned == group:
            return page, participant_id, blocked
        page.context.close()
    pytest.fail(f"no participant was assigned to {group!r} in {MAX_ENROLMENTS} enrolments")


def follow_instructions(page: Page, server: LiveServer, folder: Path) -> None:
    step = page.locator("[data-step]:not([hidden])")
    expect(step.get_by_role("heading", name="Meet the robot")).to_be_visible()
    expect(step.get_by_role("button", name="Replay")).to_be_enabled()
    shoot(page, folder, "03-instructions-robot")
    step.get_by_role("button", name="Next").click()

    expect(step.get_by_role("heading", name="What is a via point?")).to_be_visible()
    next_button = step.get_by_role("button", name="Next")
    expect(next_button).to_be_disabled()
    key_to(page, "#q-1", 90, ANGLE_STEP, ANGLE_PAGE)
    expect(page.locator("#task-angle")).to_have_class("task is-done")
    expect(next_button).to_be_disabled()
    click_slider(page, "#qd-1", 0.1)
    assert float(page.input_value("#qd-1")) <= -2.0
    expect(next_button).to_be_enabled()
    shoot(page, folder, "04-instructions-via-point")
    next_button.click()

    expect(step.get_by_role("heading", name="Your task")).to_be_visible()
    shoot(page, folder, "05-instructions-task")
    step.get_by_role("link", name="Start phase 1").click()
    page.wait_for_url(server.url("/study"))


# --- one phase -----------------------------------------------------------------------------


def set_sliders(page: Page, phase: int) -> list[tuple[float, float]]:
    """Move every slider of the phase, by keyboard and by mouse; the points they show."""
    angle_1, velocity_click_1, angle_click_2, velocity_2 = MOVES[phase]
    key_to(page, "#q-1", angle_1, ANGLE_STEP, ANGLE_PAGE)
    expect(page.locator("#q-1-readout")).to_have_text(f"{angle_1}°")
    click_slider(page, "#qd-1", velocity_click_1)
    click_slider(page, "#q-2", angle_click_2)
    key_to(page, "#qd-2", velocity_2, VELOCITY_STEP, VELOCITY_PAGE)
    expect(page.locator("#qd-2-readout")).to_have_text(f"{velocity_2:.1f} rad/s")
    return slider_points(page)


def check_no_score_anywhere(page: Page) -> None:
    """A trial that is not guided mentions no score: not its page, scripts or data."""
    expect(page.locator("#check-score")).to_have_count(0)
    assert "score" not in page.content().lower()
    # Every script and data file the page loaded, cached ones too (their bodies refetched).
    loaded = page.evaluate("performance.getEntriesByType('resource').map((entry) => entry.name)")
    fetched = [url for url in loaded if url.endswith(".js") or "/trajectory" in url]
    assert any(url.endswith("/trial.js") for url in fetched)
    for url in fetched:
        assert "score" not in httpx.get(url).text.lower(), f"{url} mentions the score"


def check_the_score(page: Page, folder: Path, name: str) -> None:
    """The score shown is 100 |det Phibar| of the points on the sliders, each time asked."""
    button = page.get_by_role("button", name="Check score")
    for _ in range(2):
        points = slider_points(page)
        expected = teaching_score(points, v_max=V_MAX)
        button.click()
        # The bar shows the server's answer: wait for it to be this check's.
        page.wait_for_function(
            "expected => Math.abs(document.getElementById('score-meter').value - expected) < 1e-9",
            arg=expected,
        )
        expect(page.locator("#score-note")).to_be_hidden()
        shown = float(page.inner_text("#score-value"))
        assert shown == pytest.approx(expected, abs=0.05)
        shoot(page, folder, name)
        # Moving a slider marks the shown score as out of date until it is checked again.
        press(page, "#q-2", "PageDown", 1)
        expect(page.locator("#score-note")).to_be_visible()


def check_reload_and_second_tab(
    page: Page, server: LiveServer, participant_id: int, phase: int, points: list
) -> None:
    wait_for_saved_draft(page, server, participant_id, points)
    page.reload()
    expect(page.locator("#phase-label")).to_have_text(f"Phase {phase} of {PHASES}")
    assert slider_points(page) == points
    second_tab = page.context.new_page()
    second_tab.goto(server.url("/"))
    second_tab.wait_for_url(server.url("/study"))
    expect(second_tab.locator("#phase-label")).to_have_text(f"Phase {phase} of {PHASES}")
    assert slider_points(second_tab) == points
    second_tab.close()


def switch_away_and_back(page: Page) -> None:
    """The page is hidden (another tab, a minimised window), then shown again.

    Headless Chromium never hides a page, so the browser's visibility is set by hand.
    """
    page.evaluate(
        """() => {
          for (const state of ["hidden", "visible"]) {
            Object.defineProperty(document, "visibilityState", {
              configurable: true,
              get: () => state,
            });
            document.dispatchEvent(new Event("visibilitychange"));
          }
        }"""
    )


# What the browser says of a request whose answer lose_first_answer cut off.
LOST_ANSWER = "net::ERR_CONNECTION_RESET"


def lose_first_answer(route: Route) -> None:
    """The request reaches the server, but its answer never reaches the page."""
    route.fetch()
    route.abort("connectionreset")


def submit(page: Page, folder: Path, name: str, *, cancel_first: bool, lose_answer: bool) -> None:
    submit_button = page.get_by_role("button", name="Submit my via points")
    dialog = page.locator("#confirm-dialog")
    summary = [
        f"Via point {i}: {page.input_value(f'#q-{i}')}°, "
        f"{float(page.input_value(f'#qd-{i}')):.1f} rad/s"
        for i in (1, 2)
    ]
    if cancel_first:
        submit_button.click()
        expect(dialog).to_be_visible()
        shoot(page, folder, f"{name}-confirm")
        page.keyboard.press("Escape")
        expect(dialog).to_be_hidden()
    submit_button.click()
    expect(dialog).to_be_visible()
    for item, text in zip(dialog.locator("li").all(), summary, strict=True):
        expect(item).to_contain_text(text)
    if lose_answer:
        page.route("**/api/participants/me/demonstrations", lose_first_answer, times=1)
    dialog.get_by_role("button", name="Submit").click()
    if lose_answer:
        banner = page.locator("#status")
        expect(banner).to_be_visible()
        expect(banner).to_contain_text("could not be reached")
        shoot(page, folder, f"{name}-network-error")
        banner.get_by_role("button", name="Try again").click()


def teach_phase(
    page: Page, server: LiveServer, participant_id: int, group: str, phase: int, folder: Path
) -> list[tuple[float, float]]:
    """Do one phase; the points submitted."""
    expect(page.locator("#phase-label")).to_have_text(f"Phase {phase} of {PHASES}")
    expect(page.get_by_role("button", name="Replay the movement")).to_be_enabled()
    name = f"{10 + phase}-phase-{phase}"
    points = set_sliders(page, phase)
    if phase == 2:
        check_reload_and_second_tab(page, server, participant_id, phase, points)
        switch_away_and_back(page)
    if is_guided(group, phase):
        check_the_score(page, folder, f"{name}-score")
        points = slider_points(page)
    else:
        check_no_score_anywhere(page)
    shoot(page, folder, name)
    submit(page, folder, name, cancel_first=phase == 1, lose_answer=phase == 4)
    return points


# --- the whole study -----------------------------------------------------------------------


@pytest.mark.parametrize(("group", "viewport"), [("target", LAPTOP), ("control", PHONE)])
@pytest.mark.expected_failure("POST", "/api/participants/me/demonstrations", LOST_ANSWER)
def test_a_participant_takes_part_from_consent_to_completion(
    group: str,
    viewport: ViewportSize,
    live_server: LiveServer,
    visitors: Callable[..., Page],
    artifacts_dir: Path,
) -> None:
    folder = artifacts_dir / f"participant-{group}"
    folder.mkdir(exist_ok=True)
    page, participant_id, blocked = enrol_into(group, visitors, live_server, viewport, folder)
    follow_instructions(page, live_server, folder)

    submitted: dict[int, list[tuple[float, float]]] = {}
    for phase in range(1, PHASES + 1):
        page.wait_for_url(live_server.url("/study"))
        submitted[phase] = teach_phase(page, live_server, participant_id, group, phase, folder)

    page.wait_for_url(live_server.url("/done"))
    code = page.inner_text("#completion-code")
    shoot(page, folder, "20-done")

    (participant,) = live_server.query(
        "SELECT completed_at, completion_code FROM participant WHERE id = ?", participant_id
    )
    assert participant["completed_at"] is not None
    assert participant["completion_code"] == code
    rows = live_server.query(
        "SELECT phase, guided, points, seconds_from_first_move FROM submission "
        "WHERE participant_id = ? ORDER BY phase",
        participant_id,
    )
    assert [row["phase"] for row in rows] == list(range(1, PHASES + 1))
    for row in rows:
        assert bool(row["guided"]) == is_guided(group, row["phase"])
        assert [tuple(point) for point in json.loads(row["points"])] == submitted[row["phase"]]
        assert row["seconds_from_first_move"] is not None
    kinds = {
        (row["kind"], row["phase"])
        for row in live_server.query(
            "SELECT kind, phase FROM event WHERE participant_id = ?", participant_id
        )
    }
    for phase in range(1, PHASES + 1):
        assert {("page_view", phase), ("trial_shown", phase), ("slider_move", phase)} <= kinds
    assert {("blur", 2), ("focus", 2)} <= kinds
    assert (("score_check", 3) in kinds) == (group == "target")

    # Coming back with the cookie leads to where the participant is: the end.
    page.goto(live_server.url("/"))
    page.wait_for_url(live_server.url("/done"))
    page.goto(live_server.url("/study"))
    page.wait_for_url(live_server.url("/done"))
    assert blocked == [], "the pages need inline script or style"


@pytest.mark.expected_failure("POST", "/api/participants", LOST_ANSWER)
def test_a_consent_whose_answer_is_lost_starts_the_same_participant_on_retry(
    live_server: LiveServer, page: Page
) -> None:
    external_id = "browser-lost-consent"
    page.goto(live_server.url(f"/?PROLIFIC_PID={external_id}"))
    page.route("**/api/participants", lose_first_answer, times=1)
    page.get_by_label("I have read the information above").check()
    page.get_by_role("button", name="Start the study").click()
    banner = page.locator("#status")
    expect(banner).to_contain_text("could not be reached")
    # The server has this participant already; without the enrolment key the retry would
    # be refused as "already started" and the participant lost.
    (row,) = live_server.query("SELECT id FROM participant WHERE external_id = ?", external_id)
    banner.get_by_role("button", name="Try again").click()
    page.wait_for_url(live_server.url("/instructions"))
    events = live_server.query(
        "SELECT kind FROM event WHERE participant_id = ? ORDER BY id", row["id"]
    )
    assert [event["kind"] for event in events][:2] == ["consent", "consent_repeated"]
    assert (
        len(live_server.query("SELECT id FROM participant WHERE external_id = ?", external_id)) == 1
    )


def test_pages_without_a_participant_lead_to_the_consent_page(
    live_server: LiveServer, page: Page
) -> None:
    for path in ("/instructions", "/study", "/done"):
        page.goto(live_server.url(path))
        page.wait_for_url(live_server.url("/"))
        expect(page.get_by_role("button", name="Start the study")).to_be_visible()
