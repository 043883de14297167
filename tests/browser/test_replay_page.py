"""The replay in the browser: after a trial with the replay feedback the participant watches
what the robot learned over the movement to teach, a reload shows it again, the page passes
axe's WCAG rules, and Continue (by keyboard) records the time spent and leads to the next
trial. One page walk (tests/replay_study.toml, the target group); a screenshot is saved.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from axe_check import run_axe
from live_site import LiveServer, serving_study_in_thread
from playwright.sync_api import Page, expect
from study_client import ORDINARY

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

REPLAY_STUDY = Path(__file__).resolve().parents[1] / "replay_study.toml"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving_study_in_thread(REPLAY_STUDY, tmp_path_factory.mktemp("replay-site")) as live:
        yield live


def _target_who_submitted_trial_1(server: LiveServer) -> str:
    """The token of a participant of the target group who has submitted trial 1 of phase 1."""
    with httpx.Client(base_url=server.base_url, timeout=30.0) as api:
        for _ in range(4):  # one block of 4 holds both groups
            token = api.post("/api/participants", json={"consent": True}).json()["token"]
            api.cookies.clear()
            headers = {"Authorization": f"Bearer {token}"}
            if api.get("/api/participants/me", headers=headers).json()["feedback"]:
                body = {"phase": 1, "trial": 1, "points": ORDINARY}
                submitted = api.post(
                    "/api/participants/me/demonstrations", json=body, headers=headers
                )
                assert submitted.status_code == 201, submitted.text
                return token
    raise AssertionError("no participant of the target group within one block")


def test_the_replay_plays_the_learnt_movement_and_continues_to_the_next_trial(
    server: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    token = _target_who_submitted_trial_1(server)
    page = visitors({"width": 1280, "height": 800})
    page.context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    page.goto(server.url("/study"))  # sent on to the replay that is their step
    page.wait_for_url(server.url("/replay"))
    expect(page.get_by_role("heading", level=1)).to_have_text("What the robot learned from you")
    canvas = page.get_by_role("img", name="over the movement you taught")
    expect(canvas).to_be_visible()
    expect(page.locator("#replay-legend li")).to_have_count(2)
    replay = page.get_by_role("button", name="Replay", exact=True)
    expect(replay).to_be_enabled()  # the learnt movement has loaded and plays
    # Playing: the clock under the drawing moves on from the start.
    expect(page.locator("#replay-clock")).not_to_have_text("t = 0.00 s")
    replay.click()  # plays again from the start (a script error would fail the watch)

    results = run_axe(page)
    page.screenshot(path=artifacts_dir / "replay-pendulum.jpg", full_page=True)
    assert not results.violations_count, results.generate_report()

    page.reload()  # the replay is still the step
    expect(page).to_have_url(server.url("/replay"))
    expect(replay).to_be_enabled()
    page.get_by_role("button", name="Continue").focus()
    page.keyboard.press("Enter")
    page.wait_for_url(server.url("/study"))
    expect(page.locator("#trial-label")).to_have_text("Trial 2 of 2")
    assert "learnt" not in page.content()
    rows = server.query("SELECT trial, feedback_seconds FROM submission")
    assert [row["trial"] for row in rows] == [1] and rows[0]["feedback_seconds"] > 0
