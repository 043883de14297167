"""A participant of each group takes part in studies/followup.toml in a real browser.

Each consents, walks through the instructions and teaches the pendulum by actions in all
twelve trials: at each of the three given states a torque, by keyboard (the slider's arrow
keys) in P1 and set on the slider elsewhere (to keep the walk quick), then submits the set
and sees the replay of what the robot learned, and continues, to the completion page.
Checked on the way: the phase and trial the page shows, the optimal action drawn after each
confirmed torque in the target group's training block P3 and nowhere else (no Confirm, no
word of it, in every other trial and in every trial of the control group), the replay after
every trial, and the database holding each trial's torques as set, the target group's
confirmed torques and the time each participant spent on each replay. One server for both.
Screenshots go to test-artifacts/followup/<group>/.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from live_site import LiveServer, serving_study_in_thread
from playwright.sync_api import Page, expect

pytestmark = pytest.mark.browser

FOLLOWUP = Path(__file__).resolve().parents[2] / "studies" / "followup.toml"
# (phase, trials) of the design, and the phase whose trials show the target group the
# optimal action.
PHASE_TRIALS = [(1, 1), (2, 1), (3, 8), (4, 1), (5, 1)]
TRAINING_PHASE = 3
GIVEN_STATES = 3
TORQUE_STEP = 0.1  # the slider's step [N·m], one arrow key press
MAX_ENROLMENTS = 6
# A busy machine: allow for slow answers rather than fail on a busy moment.
NEXT_PAGE_MS = 30_000


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving_study_in_thread(FOLLOWUP, tmp_path_factory.mktemp("followup-site")) as live:
        yield live


def torques(phase: int, trial: int) -> list[float]:
    """The torques set in a trial, on the slider's steps, different at each state and in each
    trial (the keyboard's in P1 a few presses away from zero)."""
    if phase == 1:
        return [1.5, -2.0, 0.5]
    return [round(((phase * 7 + trial * 3 + 5 * i) % 40 - 20) * 0.5, 1) for i in range(3)]


def enrol_into(group: str, visitors: Callable[..., Page], server: LiveServer) -> tuple[Page, int]:
    """A new participant of ``group``, who consents on the consent page."""
    for attempt in range(MAX_ENROLMENTS):
        page = visitors()
        external_id = f"followup-{group}-{attempt}"
        page.goto(server.url(f"/?PROLIFIC_PID={external_id}"))
        page.get_by_label("I have read the information above").check()
        page.get_by_role("button", name="Start the study").click()
        page.wait_for_url(server.url("/instructions"))
        (row,) = server.query(
            'SELECT id, "group" FROM participant WHERE external_id = ?', external_id
        )
        if row["group"] == group:
            return page, row["id"]
        page.context.close()
    pytest.fail(f"no participant was assigned to {group!r} in {MAX_ENROLMENTS} enrolments")


def walk_through(page: Page, server: LiveServer) -> None:
    """The instructions' three steps: the robot, a torque to set, the task."""
    step = page.locator("[data-step]:not([hidden])")
    step.get_by_role("button", name="Next").click()
    page.fill("#action-u", "6")
    expect(page.locator("#task-action")).to_have_class("task is-done")
    step.get_by_role("button", name="Next").click()
    step.get_by_role("link", name="Start phase 1").click()
    page.wait_for_url(server.url("/study"))


def set_torque(page: Page, torque: float, *, by_keyboard: bool) -> None:
    slider = page.locator("#action-u")
    if by_keyboard:
        slider.focus()
        presses = round(abs(torque) / TORQUE_STEP)
        for _ in range(presses):
            page.keyboard.press("ArrowRight" if torque > 0 else "ArrowLeft")
        expect(page.locator("#action-u-readout")).to_have_text(f"{torque:.1f} N·m")
    else:  # what was set is checked where it is stored, at the end
        slider.fill(str(torque))


def teach_trial(
    page: Page, phase: int, trial: int, trials_total: int, *, shows_optimal: bool, folder: Path
) -> None:
    """Set the trial's three torques (confirming each where the optimal action is shown),
    submit them, and continue from the replay. The page is checked closely in the first
    trial of each phase; the training block's later trials are walked more quickly."""
    first = trial == 1
    expect(page.locator("#phase-label")).to_have_text(
        f"Phase {phase} of {len(PHASE_TRIALS)}", timeout=NEXT_PAGE_MS
    )
    if trials_total > 1:
        expect(page.locator("#trial-label")).to_have_text(f"Trial {trial} of {trials_total}")
    if first:
        expect(page.get_by_role("button", name="Replay the movement")).to_be_enabled()
    confirm = page.locator("#confirm-action")
    description = page.locator("#state-description")
    expect(confirm).to_have_count(1 if shows_optimal else 0)
    for index, torque in enumerate(torques(phase, trial)):
        if first:
            expect(page.locator("#state-title")).to_have_text(
                f"State {index + 1} of {GIVEN_STATES}"
            )
        set_torque(page, torque, by_keyboard=phase == 1)
        if shows_optimal:
            confirm.click()
            expect(confirm).to_have_text("Confirmed")
            expect(description).to_contain_text("The optimal action here: ")
        if index + 1 < GIVEN_STATES:
            page.get_by_role("button", name="Next state").click()
    if phase == 1:
        page.screenshot(path=folder / "01-p1-by-keyboard.jpg", full_page=True)
    if (phase, trial) == (TRAINING_PHASE, 1):
        page.screenshot(path=folder / "02-p3-trial-1.jpg", full_page=True)
    if not shows_optimal:  # not a word of it on the page as it is now, the last state's text too
        expect(description).to_contain_text(f"State {GIVEN_STATES} of {GIVEN_STATES}")
        assert "optimal" not in page.content().lower()

    page.get_by_role("button", name="Submit my actions").click()
    dialog = page.locator("#confirm-dialog")
    expect(dialog.locator("#confirm-summary li")).to_have_count(GIVEN_STATES)
    dialog.get_by_role("button", name="Submit").click()

    page.wait_for_url(page.url.replace("/study", "/replay"), timeout=NEXT_PAGE_MS)
    expect(page.get_by_role("heading", level=1)).to_have_text("What the robot learned from you")
    if trials_total > 1:
        expect(page.locator("#trial-label")).to_have_text(f"Trial {trial} of {trials_total}")
    # Loaded (the learnt movement has come and plays): Continue then cuts off no request.
    expect(page.get_by_role("button", name="Replay", exact=True)).to_be_enabled(
        timeout=NEXT_PAGE_MS
    )
    if phase == 1:
        expect(page.locator("#replay .lead")).to_contain_text("from the actions you just submitted")
        page.screenshot(path=folder / "03-replay-p1.jpg", full_page=True)
    page.get_by_role("button", name="Continue").click()


@pytest.mark.parametrize("group", ["target", "control"])
def test_a_participant_of_each_group_takes_the_followup_study(
    group: str, server: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    folder = artifacts_dir / "followup" / group
    folder.mkdir(parents=True, exist_ok=True)
    page, participant_id = enrol_into(group, visitors, server)
    walk_through(page, server)
    last = PHASE_TRIALS[-1]
    for phase, trials_total in PHASE_TRIALS:
        shows = group == "target" and phase == TRAINING_PHASE
        for trial in range(1, trials_total + 1):
            teach_trial(page, phase, trial, trials_total, shows_optimal=shows, folder=folder)
            if (phase, trial) != last:
                page.wait_for_url(server.url("/study"), timeout=NEXT_PAGE_MS)
    page.wait_for_url(server.url("/done"), timeout=NEXT_PAGE_MS)
    expect(page.locator("#completion-code")).to_be_visible()
    page.screenshot(path=folder / "04-done.jpg", full_page=True)

    rows = server.query(
        "SELECT phase, trial, demonstration, actions, feedback_seconds FROM submission"
        " WHERE participant_id = ? ORDER BY phase, trial",
        participant_id,
    )
    expected = [(phase, trial) for phase, total in PHASE_TRIALS for trial in range(1, total + 1)]
    assert [(row["phase"], row["trial"]) for row in rows] == expected
    for row in rows:
        assert row["demonstration"] == "actions"
        assert json.loads(row["actions"]) == [[u] for u in torques(row["phase"], row["trial"])]
        assert row["feedback_seconds"] is not None and row["feedback_seconds"] > 0
    reveals = server.query(
        "SELECT phase, trial, action FROM optimal_action_reveal WHERE participant_id = ?",
        participant_id,
    )
    shown = sorted((row["phase"], row["trial"]) for row in reveals)
    assert shown == (
        sorted((TRAINING_PHASE, trial) for trial in range(1, 9) for _ in range(GIVEN_STATES))
        if group == "target"
        else []
    )
