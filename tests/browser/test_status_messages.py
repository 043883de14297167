"""The messages of static/js/api.js in the browser: they stay true, never cover a control and
can be closed, at laptop and at phone size.

Where a participant meets them first (studies/followup.toml, the target group's training
block P3, trial 1): "Submit my actions" pressed before every action is confirmed names the
states not confirmed yet, under the Submit button. It is rewritten as states are confirmed,
closed by its button (focus back on Submit), and gone once all are confirmed; Submit then
opens the confirmation under the mouse. A confirmation whose answer is lost shows what failed
with Try again and Close: closing it gives the Confirm button back. While the server answers
503 the calm notice says so, also closable, and goes once the answer comes. None of them
covers a control of the page, wherever the page is scrolled. axe's rules hold with each shown.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from axe_check import assert_no_violation
from live_site import LiveServer, serving_study_in_thread
from playwright.sync_api import Locator, Page, Route, ViewportSize, expect

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

FOLLOWUP = Path(__file__).resolve().parents[2] / "studies" / "followup.toml"
TRAINING_PHASE = 3
OPTIMAL_ACTION_URL = "/api/participants/me/optimal-action"
VIEWPORTS: dict[str, ViewportSize] = {
    "laptop": {"width": 1366, "height": 900},
    "phone": {"width": 390, "height": 844},
}
# One block of the design holds both groups.
BLOCK_SIZE = 4
# A busy machine: allow for slow answers rather than fail on a busy moment.
ANSWER_MS = 20_000

# The controls of the page a message lies over, at the page's scroll now, at its top and at
# its bottom: each as "tag#id text". Empty when the message is hidden.
COVERED_CONTROLS = """
(message) => {
  const covered = new Set();
  const controls = [...document.querySelectorAll("button, input, a[href], select, textarea")]
    .filter((control) => !message.contains(control) && control.checkVisibility());
  const overlap = (a, b) =>
    a.left < b.right && b.left < a.right && a.top < b.bottom && b.top < a.bottom;
  const now = window.scrollY;
  for (const y of [now, 0, document.documentElement.scrollHeight]) {
    window.scrollTo(0, y);
    const box = message.getBoundingClientRect();
    if (box.width === 0 || box.height === 0) continue;
    for (const control of controls) {
      if (overlap(box, control.getBoundingClientRect())) {
        covered.add(`${control.tagName.toLowerCase()}#${control.id} ${control.textContent.trim()}`);
      }
    }
  }
  window.scrollTo(0, now);
  return [...covered];
}
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving_study_in_thread(FOLLOWUP, tmp_path_factory.mktemp("messages-site")) as live:
        yield live


def _at_the_training_block(server: LiveServer, name: str) -> str:
    """The token of a participant of the target group at P3, trial 1: P1 and P2 taught (all
    torques zero) and their replays continued."""
    with httpx.Client(base_url=server.base_url, timeout=60.0) as api:
        for attempt in range(BLOCK_SIZE):
            external_id = f"{name}-{attempt}"
            body = {"consent": True, "external_id": external_id}
            enrolled = api.post("/api/participants", json=body)
            assert enrolled.status_code == 201, enrolled.text
            token = enrolled.json()["token"]
            api.cookies.clear()
            (row,) = server.query(
                'SELECT "group" FROM participant WHERE external_id = ?', external_id
            )
            if row["group"] != "target":
                continue
            headers = {"Authorization": f"Bearer {token}"}
            for phase in range(1, TRAINING_PHASE):
                taught = {"phase": phase, "actions": [0.0, 0.0, 0.0]}
                submitted = api.post(
                    "/api/participants/me/demonstrations", json=taught, headers=headers
                )
                assert submitted.status_code == 201, submitted.text
                went_on = api.post(
                    f"/api/participants/me/trials/{phase}/1/continue", headers=headers
                )
                assert went_on.is_success, went_on.text
            return token
    raise AssertionError("no participant of the target group within one block")


def _open_trial(page: Page, server: LiveServer, token: str) -> None:
    page.context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    page.goto(server.url("/study"))
    expect(page.locator("#phase-label")).to_have_text("Phase 3 of 5")
    expect(page.locator("#trial-label")).to_have_text("Trial 1 of 8")


def _assert_covers_nothing(message: Locator) -> None:
    assert message.evaluate(COVERED_CONTROLS) == [], "the message lies over these controls"


def _confirm(page: Page, state: int) -> None:
    expect(page.locator("#state-title")).to_have_text(f"State {state} of 3")
    page.get_by_role("button", name="Confirm this action").click()
    expect(page.locator("#confirm-action")).to_have_text("Confirmed")


@pytest.mark.parametrize("viewport", VIEWPORTS.values(), ids=VIEWPORTS.keys())
def test_submitting_before_confirming_says_what_is_left_until_nothing_is(
    server: LiveServer,
    visitors: Callable[..., Page],
    viewport: ViewportSize,
    artifacts_dir: Path,
) -> None:
    token = _at_the_training_block(server, f"early-submit-{viewport['width']}")
    page = visitors(viewport)
    _open_trial(page, server, token)
    submit = page.get_by_role("button", name="Submit my actions")
    banner = page.locator("#status")
    message = page.locator("#status-message")

    submit.click()
    expect(banner).to_be_visible()
    expect(message).to_have_text(
        "Please confirm your action at every state before you submit. "
        "Not confirmed yet: state 1, 2, 3."
    )
    expect(page.locator("#confirm-dialog")).not_to_be_visible()
    _assert_covers_nothing(banner)
    assert_no_violation(page)
    page.screenshot(
        path=artifacts_dir / f"status-early-submit-{viewport['width']}.jpg", full_page=True
    )

    _confirm(page, 1)  # the message follows: state 1 is confirmed now
    expect(message).to_have_text(
        "Please confirm your action at every state before you submit. "
        "Not confirmed yet: state 2, 3."
    )
    banner.get_by_role("button", name="Close").click()
    expect(banner).to_be_hidden()
    expect(submit).to_be_focused()

    submit.click()
    expect(message).to_contain_text("Not confirmed yet: state 2, 3.")
    page.get_by_role("button", name="Next state").click()
    _confirm(page, 2)
    expect(message).to_contain_text("Not confirmed yet: state 3.")
    _assert_covers_nothing(banner)
    page.get_by_role("button", name="Next state").click()
    _confirm(page, 3)
    expect(banner).to_be_hidden()  # nothing is left to confirm: nothing is said

    # The mouse reaches Submit where it is drawn: nothing lies over it.
    submit.scroll_into_view_if_needed()
    box = submit.bounding_box()
    assert box is not None
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    dialog = page.locator("#confirm-dialog")
    expect(dialog).to_be_visible()
    dialog.get_by_role("button", name="Submit").click()
    page.wait_for_url(server.url("/replay"), timeout=ANSWER_MS)


def _lose_the_answer(route: Route) -> None:
    """The request reaches the server, but its answer never reaches the page."""
    route.fetch()
    route.abort("connectionreset")


def _briefly_unavailable(route: Route) -> None:
    route.fulfill(
        status=503,
        headers={"Retry-After": "1", "Content-Type": "application/json"},
        body='{"detail": "the database is briefly unavailable"}',
    )


@pytest.mark.parametrize("viewport", VIEWPORTS.values(), ids=VIEWPORTS.keys())
@pytest.mark.expected_failure("POST", OPTIMAL_ACTION_URL, "net::ERR_CONNECTION_RESET")
@pytest.mark.expected_failure("POST", OPTIMAL_ACTION_URL, 503)
def test_a_failure_and_a_wait_are_said_under_their_button_and_can_be_closed(
    server: LiveServer,
    visitors: Callable[..., Page],
    viewport: ViewportSize,
    artifacts_dir: Path,
) -> None:
    token = _at_the_training_block(server, f"lost-answer-{viewport['width']}")
    page = visitors(viewport)
    _open_trial(page, server, token)
    confirm = page.get_by_role("button", name="Confirm this action")
    banner = page.locator("#status")

    page.route(f"**{OPTIMAL_ACTION_URL}", _lose_the_answer, times=1)
    confirm.click()
    expect(banner).to_contain_text(
        "Confirming your action failed: The server could not be reached."
    )
    expect(banner.get_by_role("button", name="Try again")).to_be_visible()
    _assert_covers_nothing(banner)
    assert_no_violation(page)
    page.screenshot(path=artifacts_dir / f"status-failed-{viewport['width']}.jpg", full_page=True)
    # Closed instead of tried again: the action is given up and its button given back.
    banner.get_by_role("button", name="Close").click()
    expect(banner).to_be_hidden()
    expect(confirm).to_be_enabled()
    expect(confirm).to_be_focused()
    confirm.click()  # the server recorded the first: it answers with it again
    expect(page.locator("#confirm-action")).to_have_text("Confirmed")

    page.get_by_role("button", name="Next state").click()
    page.route(f"**{OPTIMAL_ACTION_URL}", _briefly_unavailable, times=2)
    notice = page.locator("#retrying")
    page.get_by_role("button", name="Confirm this action").click()
    expect(notice).to_contain_text("briefly unavailable")
    expect(banner).to_be_hidden()
    _assert_covers_nothing(notice)
    assert_no_violation(page)
    page.screenshot(path=artifacts_dir / f"status-waiting-{viewport['width']}.jpg", full_page=True)
    notice.get_by_role("button", name="Close").click()
    expect(notice).to_be_hidden()
    # The page goes on retrying by itself, and the answer comes.
    expect(page.locator("#confirm-action")).to_have_text("Confirmed", timeout=ANSWER_MS)
    expect(notice).to_be_hidden()
