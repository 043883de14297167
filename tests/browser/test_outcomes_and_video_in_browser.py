"""In Chromium: each outcome's redirect to the recruiter, and the instruction video playing.

A server of its own runs a study file with Prolific codes for every outcome and the tiny
test video (tests/media) with its captions. Prolific is not reached (no network here): the
test sees the browser's navigation to it, which is where the participant was sent.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from axe_check import run_axe
from live_site import LiveServer, serving
from playwright.sync_api import Page, Request, expect

pytestmark = [pytest.mark.browser, pytest.mark.slow]

MEDIA = Path(__file__).resolve().parents[1] / "media"
PROLIFIC = "https://app.prolific.com/submissions/complete?cc="
STUDY = """\
[completion]
completed = {code = "I2PWSFRG"}
declined = {code = "C1NOCONS"}
closed = {code = "C2CLOSED"}

[instruction_video]
file = "intro.webm"
captions = "intro.vtt"
"""
PHASES = 6
POINTS = [{"q": 1.2, "qd": -0.5}, {"q": -0.3, "qd": 2.5}]
RECORD_POLICY_VIOLATIONS = """
window.__violations = [];
document.addEventListener("securitypolicyviolation", (event) => {
  window.__violations.push(`${event.violatedDirective} blocked ${event.blockedURI}`);
});
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("outcomes-server")
    shutil.copy(MEDIA / "instructions.webm", folder / "intro.webm")
    shutil.copy(MEDIA / "instructions.vtt", folder / "intro.vtt")
    (folder / "study.toml").write_text(STUDY, encoding="utf-8")
    with serving(folder, TEACHLAB_STUDY_FILE=str(folder / "study.toml")) as running:
        yield running


def _visitor(visitors: Callable[..., Page]) -> Page:
    page = visitors()
    page.add_init_script(RECORD_POLICY_VIOLATIONS)
    return page


def _sent_to(page: Page, url: str) -> Callable[[Request], bool]:
    """Whether a request is the page's navigation to ``url`` (Prolific is not reached here:
    that the browser went there is what counts)."""
    return lambda request: request.url == url and request.frame == page.main_frame


def _consent(page: Page, server: LiveServer, external_id: str) -> None:
    page.goto(server.url(f"/?PROLIFIC_PID={external_id}"))
    page.get_by_label("I have read the information above").check()
    page.get_by_role("button", name="Start the study").click()
    page.wait_for_url(server.url("/instructions"))


def _no_policy_violations(page: Page) -> None:
    assert page.evaluate("window.__violations") == []


def test_declining_consent_returns_to_prolific_with_the_declined_code(
    server: LiveServer, visitors: Callable[..., Page]
) -> None:
    page = _visitor(visitors)
    page.goto(server.url("/?PROLIFIC_PID=decliner"))
    with page.expect_request(_sent_to(page, PROLIFIC + "C1NOCONS")) as declined:
        page.get_by_role("link", name="I do not want to take part").click()
    assert declined.value.is_navigation_request()
    assert not server.query("SELECT id FROM participant WHERE external_id = 'decliner'")


def test_a_finished_participant_returns_to_prolific_with_the_completed_code(
    server: LiveServer, visitors: Callable[..., Page]
) -> None:
    page = _visitor(visitors)
    _consent(page, server, "finisher")
    # The phases through the API with the browser's own cookie; the pages are tested elsewhere.
    for phase in range(1, PHASES + 1):
        answer = page.request.post(
            server.url("/api/participants/me/demonstrations"),
            data={"phase": phase, "points": POINTS},
        )
        assert answer.status == 201, answer.text()
    with page.expect_request(_sent_to(page, PROLIFIC + "I2PWSFRG")) as completed:
        page.evaluate("location.assign('/study')")  # /study sends a finished one to /done
    assert completed.value.is_navigation_request()
    (row,) = server.query("SELECT completion_code FROM participant WHERE external_id = 'finisher'")
    assert row["completion_code"]


def test_the_instruction_video_plays_with_captions_and_is_logged(
    server: LiveServer, visitors: Callable[..., Page]
) -> None:
    page = _visitor(visitors)
    _consent(page, server, "watcher")
    step = page.locator("[data-step]:not([hidden])")
    expect(step.get_by_role("heading", name="Watch the introduction")).to_be_visible()
    video = page.locator("#instruction-video")
    expect(video).to_be_visible()
    axe = run_axe(page)
    assert axe.violations_count == 0, axe.generate_report()
    # The captions are loaded and shown: both cues of the test file.
    page.wait_for_function(
        "() => { const t = document.querySelector('#instruction-video').textTracks[0];"
        " return t && t.mode === 'showing' && t.cues && t.cues.length === 2; }"
    )
    track = video.evaluate("v => ({kind: v.textTracks[0].kind, lang: v.textTracks[0].language})")
    assert track == {"kind": "captions", "lang": "en"}
    # Muted, a video may play without a click (Chromium's autoplay policy).
    video.evaluate("v => { v.muted = true; return v.play(); }")
    page.wait_for_function("() => document.querySelector('#instruction-video').ended")

    def logged() -> list[dict[str, object]]:
        rows = server.query(
            "SELECT e.payload FROM event e JOIN participant p ON p.id = e.participant_id "
            "WHERE p.external_id = 'watcher' AND e.kind = 'video_progress'"
        )
        return [json.loads(row["payload"]) for row in rows]

    deadline = time.monotonic() + 10
    while not logged() and time.monotonic() < deadline:
        time.sleep(0.1)
    (progress,) = logged()
    assert progress["reason"] == "ended"
    assert progress["duration_seconds"] == pytest.approx(2.0, abs=0.1)
    assert progress["watched_seconds"] == pytest.approx(2.0, abs=0.1)

    step.get_by_role("button", name="Next").click()
    expect(step.get_by_role("heading", name="Meet the robot")).to_be_visible()
    expect(step.get_by_role("button", name="Replay")).to_be_enabled()
    expect(step.locator(".step-count")).to_have_text("Step 2 of 4")
    _no_policy_violations(page)
