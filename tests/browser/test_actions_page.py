"""An actions trial in the browser (SPEC 7), with the optimal action, by keyboard alone: the
participant sets the pendulum's torque at each given state with the slider's arrow keys,
confirms it, sees the optimal action beside theirs (the confirmed state's inputs fixed,
also after a reload), cannot submit before every state is confirmed, and submits the set.
The page passes axe's WCAG rules with an optimal action drawn; a screenshot is saved. One
page walk (tests/actions_study.toml, the target group, phase 2 trial 1).

The arm's actions page too (tests/arm_actions_study.toml, the target group, phase 2): the
force set by dragging its arrow's tip with the mouse and with the two labelled inputs, both
held to |F| <= F_max when pushed beyond it, each confirmed beside the optimal force, axe's
rules, a screenshot, and the forces stored as set.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from axe_check import run_axe
from live_site import LiveServer, serving_study_in_thread
from playwright.sync_api import Page, expect
from study_client import ARM_ORDINARY, ORDINARY

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

ACTIONS_STUDY = Path(__file__).resolve().parents[1] / "actions_study.toml"
ARM_ACTIONS_STUDY = Path(__file__).resolve().parents[1] / "arm_actions_study.toml"
F_MAX = 15.0  # the arm study's bound [N]
FORCE_STEP = 0.1  # the force inputs' step [N]
# static/js/arm.js's view: x from VIEW_LOW to VIEW_HIGH, y from BELOW_ELBOW under the
# lowest elbow (the upper link's length below the floor) to VIEW_HIGH, fitted to the canvas
# and centred; static/js/action-views.js draws a force at the bound 0.6 m long.
VIEW_LOW, VIEW_HIGH, BELOW_ELBOW, UPPER_LINK, METRES_AT_BOUND = -0.5, 2.5, 0.12, 1.0, 0.6


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving_study_in_thread(ACTIONS_STUDY, tmp_path_factory.mktemp("actions-site")) as live:
        yield live


@pytest.fixture(scope="module")
def arm_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("arm-actions-site")
    with serving_study_in_thread(ARM_ACTIONS_STUDY, folder) as live:
        yield live


def _target_in_the_actions_block(server: LiveServer, points: list[dict[str, float]]) -> str:
    """The token of a participant of the target group at phase 2, trial 1 (actions), who
    has submitted ``points`` in phase 1."""
    # Long enough for the arm's first submission on a busy machine.
    with httpx.Client(base_url=server.base_url, timeout=120.0) as api:
        for _ in range(4):  # one block of 4 holds both groups
            token = api.post("/api/participants", json={"consent": True}).json()["token"]
            api.cookies.clear()
            headers = {"Authorization": f"Bearer {token}"}
            body = {"phase": 1, "points": points}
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
    server: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    token = _target_in_the_actions_block(server, ORDINARY)
    page = visitors({"width": 1280, "height": 900})
    page.context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    heading = page.locator("#state-title")
    torque = page.get_by_role("slider", name="Torque")
    readout = page.locator("#action-u-readout")
    confirm = page.locator("#confirm-action")
    description = page.locator("#state-description")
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

    results = run_axe(page)
    page.screenshot(path=artifacts_dir / "actions-pendulum-optimal.jpg", full_page=True)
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
    expect(page.locator("#confirm-summary li").nth(1)).to_have_text("State 2: 2.0 N·m clockwise")
    _press(page, "#confirm-submit", "Enter")
    page.wait_for_url(server.url("/replay"))  # the target group's replay of trial 1
    rows = server.query("SELECT trial, demonstration, actions FROM submission WHERE phase = 2")
    assert [(row["trial"], row["demonstration"]) for row in rows] == [(1, "actions")]
    assert json.loads(rows[0]["actions"]) == [[1.5], [-2.0], [0.0]]
    reveals = server.query('SELECT "index" FROM optimal_action_reveal ORDER BY "index"')
    assert [row["index"] for row in reveals] == [0, 1, 2]


def _on_canvas(page: Page, x: float, y: float) -> tuple[float, float]:
    """Where the world point (x, y) [m] is on the screen of the state's drawing, as arm.js
    maps it (scrolled into view: a pointer acts only on what is shown)."""
    canvas = page.locator("#state-canvas")
    canvas.scroll_into_view_if_needed()
    box = canvas.bounding_box()
    assert box is not None
    low = min(VIEW_LOW, -UPPER_LINK - BELOW_ELBOW)
    across, upwards = VIEW_HIGH - VIEW_LOW, VIEW_HIGH - low
    scale = min(box["width"] / across, box["height"] / upwards)
    return (
        box["x"] + box["width"] / 2 + scale * (x - (VIEW_LOW + across / 2)),
        box["y"] + box["height"] / 2 - scale * (y - (low + upwards / 2)),
    )


def _drag_force_tip(page: Page, hand: tuple[float, float], force: tuple[float, float]) -> None:
    """Drag the force arrow's tip from the hand (no force yet) to where ``force`` [N] ends."""
    per_newton = METRES_AT_BOUND / F_MAX
    start = _on_canvas(page, *hand)
    end = _on_canvas(page, hand[0] + force[0] * per_newton, hand[1] + force[1] * per_newton)
    page.mouse.move(*start)
    page.mouse.down()
    page.mouse.move(*end, steps=4)
    page.mouse.up()


def _shown_force(page: Page) -> tuple[float, float]:
    return (float(page.input_value("#action-fx")), float(page.input_value("#action-fy")))


def test_the_arm_s_force_is_dragged_or_typed_held_to_its_bound_and_confirmed(
    arm_server: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    token = _target_in_the_actions_block(arm_server, ARM_ORDINARY)
    page = visitors({"width": 1280, "height": 900})
    page.context.add_cookies(
        [{"name": PARTICIPANT_COOKIE, "value": token, "url": arm_server.base_url}]
    )
    fx = page.get_by_label("Force x in N (to the right)")
    fy = page.get_by_label("Force y in N (upwards)")
    confirm = page.locator("#confirm-action")
    description = page.locator("#state-description")
    set_forces: list[tuple[float, float]] = []
    page.goto(arm_server.url("/study"))
    expect(page.locator("#state-title")).to_have_text("State 1 of 5")
    # State 1, the hand at (0.5, 0.5) m: dragged to (6, 3) N, within a pixel's newtons.
    _drag_force_tip(page, (0.5, 0.5), (6.0, 3.0))
    assert _shown_force(page) == pytest.approx((6.0, 3.0), abs=0.35)
    # Dragged on far past the bound: held on it, in the drag's direction.
    _drag_force_tip(page, (0.5, 0.5), (40.0, 0.0))
    held = _shown_force(page)
    assert F_MAX - FORCE_STEP <= math.hypot(*held) <= F_MAX
    assert held[0] == pytest.approx(F_MAX, abs=0.2) and abs(held[1]) < 0.5
    expect(page.locator("#action-force-readout")).to_contain_text("15.0 N")
    set_forces.append(held)
    confirm.click()
    expect(confirm).to_have_text("Confirmed")
    expect(description).to_contain_text("The optimal action here: ")
    expect(fx).to_be_disabled()

    # State 2: the two inputs, typed; a component pushed past the bound is held back.
    page.get_by_role("button", name="Next state").click()
    expect(page.locator("#state-title")).to_have_text("State 2 of 5")
    assert "optimal action here" not in description.inner_text()
    fx.fill("2.5")
    fy.fill("-1.5")
    assert _shown_force(page) == (2.5, -1.5)
    fx.fill("14")
    fy.fill("10")  # |(14, 10)| = 17.2 N: fy held at the room 14 N leaves, 5.3 N
    assert _shown_force(page) == (14.0, 5.3)
    set_forces.append((14.0, 5.3))
    confirm.click()
    expect(confirm).to_have_text("Confirmed")
    expect(description).to_contain_text("The optimal action here: ")

    results = run_axe(page)
    page.screenshot(path=artifacts_dir / "actions-arm-optimal.jpg", full_page=True)
    assert not results.violations_count, results.generate_report()

    for index in range(3, 6):  # no force at the other states, each confirmed
        page.get_by_role("button", name="Next state").click()
        expect(page.locator("#state-title")).to_have_text(f"State {index} of 5")
        confirm.click()
        expect(confirm).to_have_text("Confirmed")
        set_forces.append((0.0, 0.0))
    page.get_by_role("button", name="Submit my actions").click()
    expect(page.locator("#confirm-summary li")).to_have_count(5)
    page.locator("#confirm-submit").click()
    page.wait_for_url(arm_server.url("/done"))  # the study's last trial, no replay
    (row,) = arm_server.query("SELECT actions FROM submission WHERE phase = 2")
    assert json.loads(row["actions"]) == [list(force) for force in set_forces]
    reveals = arm_server.query('SELECT "index" FROM optimal_action_reveal ORDER BY "index"')
    assert [row["index"] for row in reveals] == [0, 1, 2, 3, 4]
