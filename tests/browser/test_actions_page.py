"""An actions trial in the browser (SPEC 7), with the optimal action, by keyboard alone: the
participant sets the pendulum's torque at each given state with the slider's arrow keys,
confirms it, sees the optimal action beside theirs (the confirmed state's inputs fixed,
also after a reload), cannot submit before every state is confirmed, and submits the set.
The page passes axe's WCAG rules with an optimal action drawn; a screenshot is saved. One
page walk (tests/actions_study.toml, the target group, phase 2 trial 1).
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from axe_playwright_python.base import AXE_SCRIPT, AxeResults
from live_site import LiveServer, serving_in_thread
from page_watch import PageWatch
from playwright.sync_api import Browser, Page, expect
from study_client import ORDINARY

from app.config import Settings
from app.db import migrate_to_head
from app.main import create_app
from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

ACTIONS_STUDY = Path(__file__).resolve().parents[1] / "actions_study.toml"
AXE_OPTIONS = {
    "runOnly": {"type": "tag", "values": ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]},
    "resultTypes": ["violations"],
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("actions-site")
    database_url = f"sqlite:///{folder / 'study.db'}"
    migrate_to_head(database_url)
    settings = Settings(
        database_url=database_url, study_file=ACTIONS_STUDY, admin_token=secrets.token_urlsafe(32)
    )
    app = create_app(settings)
    try:
        with serving_in_thread(folder, app) as live:
            yield live
    finally:
        app.state.engine.dispose()


def _target_in_the_actions_block(server: LiveServer) -> str:
    """The token of a participant of the target group at phase 2, trial 1 (actions)."""
    with httpx.Client(base_url=server.base_url, timeout=30.0) as api:
        for _ in range(4):  # one block of 4 holds both groups
            token = api.post("/api/participants", json={"consent": True}).json()["token"]
            api.cookies.clear()
            headers = {"Authorization": f"Bearer {token}"}
            body = {"phase": 1, "points": ORDINARY}
            submitted = api.post("/api/participants/me/demonstrations", json=body, headers=headers)
            assert submitted.status_code == 201, submitted.text
            if (
                "optimal_action"
                in api.get("/api/participants/me", headers=headers).json()["feedback"]
            ):
                return token
    raise AssertionError("no participant of the target group within one block")


def _press(page: Page, selector: str, key: str, times: int = 1) -> None:
    page.locator(selector).focus()
    for _ in range(times):
        page.keyboard.press(key)


def test_the_torque_is_set_confirmed_beside_the_optimal_one_and_submitted_by_keyboard(
    server: LiveServer, browser: Browser, request: pytest.FixtureRequest, artifacts_dir: Path
) -> None:
    token = _target_in_the_actions_block(server)
    watch = PageWatch(request.node)
    context = watch.watch(browser.new_context(viewport={"width": 1280, "height": 900}))
    context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    page = context.new_page()
    heading = page.locator("#state-title")
    torque = page.get_by_role("slider", name="Torque")
    readout = page.locator("#action-u-readout")
    confirm = page.locator("#confirm-action")
    description = page.locator("#state-description")
    try:
        page.goto(server.url("/study"))
        expect(heading).to_have_text("State 1 of 3")
        expect(page.get_by_role("img", name="The pendulum at the state shown")).to_be_visible()
        expect(page.locator("#previous-state")).to_be_disabled()
        _press(page, "#action-u", "ArrowRight", 15)
        expect(readout).to_have_text("1.5 N·m")
        expect(torque).to_have_attribute("aria-valuetext", "1.5 N·m anticlockwise")
        expect(description).to_contain_text("State 1 of 3")
        assert "optimal action here" not in description.inner_text()
        _press(page, "#confirm-action", "Enter")
        expect(confirm).to_have_text("Confirmed")
        expect(torque).to_be_disabled()
        expect(description).to_contain_text("The optimal action here: ")

        page.reload()  # the confirmed action and its optimal one come back, fixed
        expect(heading).to_have_text("State 1 of 3")
        expect(torque).to_be_disabled()
        expect(torque).to_have_value("1.5")
        expect(description).to_contain_text("The optimal action here: ")

        _press(page, "#next-state", "Enter")
        expect(heading).to_have_text("State 2 of 3")
        expect(torque).to_be_enabled()
        expect(torque).to_have_value("0")
        # The optimal action is that state's only: none drawn or said at a new state.
        assert "optimal action here" not in description.inner_text()
        _press(page, "#action-u", "ArrowLeft", 20)
        expect(readout).to_have_text("-2.0 N·m")
        _press(page, "#confirm-action", "Enter")
        expect(confirm).to_have_text("Confirmed")

        page.evaluate(AXE_SCRIPT)
        results = AxeResults(page.evaluate("options => axe.run(document, options)", AXE_OPTIONS))
        page.screenshot(path=artifacts_dir / "actions-pendulum-optimal.png", full_page=True)
        assert not results.violations_count, results.generate_report()

        _press(page, "#next-state", "Enter")
        expect(heading).to_have_text("State 3 of 3")
        _press(page, "#submit", "Enter")  # state 3 is not confirmed yet
        expect(page.locator("#status-message")).to_contain_text("Not confirmed yet: state 3")
        expect(page.locator("#confirm-dialog")).not_to_be_visible()
        _press(page, "#confirm-action", "Enter")  # no torque at state 3
        expect(confirm).to_have_text("Confirmed")
        _press(page, "#submit", "Enter")
        expect(page.locator("#confirm-summary li")).to_have_count(3)
        expect(page.locator("#confirm-summary li").nth(1)).to_have_text(
            "State 2: 2.0 N·m clockwise"
        )
        _press(page, "#confirm-submit", "Enter")
        page.wait_for_url(server.url("/replay"))  # the target group's replay of trial 1
        watch.check()
    finally:
        context.close()
    rows = server.query("SELECT trial, demonstration, actions FROM submission WHERE phase = 2")
    assert [(row["trial"], row["demonstration"]) for row in rows] == [(1, "actions")]
    assert json.loads(rows[0]["actions"]) == [[1.5], [-2.0], [0.0]]
    reveals = server.query('SELECT "index" FROM optimal_action_reveal ORDER BY "index"')
    assert [row["index"] for row in reveals] == [0, 1, 2]
