"""The consent page and the walk-through tell the study the participant takes part in.

An actions study (studies/followup.toml: five phases of torques at three given states, a
training block of eight trials, the replay after every trial, the optimal action for the
target group in P3) is what its consent and its walk-through describe, not the paper's via
points: the consent names the trials, the torques and the replay everyone gets, and only that
the help in P3 depends on a group drawn at random; the walk-through practises a torque and
names the participant's own group's feedback, never another's. A ``[consent]`` table adds the
lab's contact, ethics reference, duration and data-handling line, or replaces the default's
text with the lab's own. Each page is opened in Chromium at laptop and phone size;
screenshots go to test-artifacts/consent/.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from live_site import LiveServer, serving_study_in_thread
from playwright.sync_api import Page, ViewportSize, expect

pytestmark = pytest.mark.browser

# The sizes the participants' walk was judged at: a laptop and a phone.
LAPTOP: ViewportSize = {"width": 1366, "height": 900}
PHONE: ViewportSize = {"width": 390, "height": 844}
FOLLOWUP = Path(__file__).resolve().parents[2] / "studies" / "followup.toml"
MAX_ENROLMENTS = 8
CONSENT_LINES = """
[consent]
contact = "Dr. Ada Example, ada.example@lab.example.org"
duration_minutes = 35
ethics_reference = "UREC 2026/114"
data_handling = "The data are kept on the university's servers for ten years, then deleted."
"""
LAB_TEXT = '''
[consent]
contact = "study-team@lab.example.org"
text = """
This is the Example Lab's information sheet for the pendulum study.

You will set torques on a pendulum for about half an hour.
Your answers are kept for ten years.

- You can stop at any time.
- <b>Nothing</b> you do here is graded.
"""
'''


def study_with(text: str, folder: Path) -> Path:
    """studies/followup.toml with its own [consent] table replaced by ``text`` (added at its
    end), written to ``folder``."""
    shipped = re.sub(
        r"^\[consent\]\n(?:[^\[\n].*\n)*", "", FOLLOWUP.read_text(encoding="utf-8"), flags=re.M
    )
    assert "[consent]" not in shipped
    path = folder / "study.toml"
    path.write_text(shipped + text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def followup(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving_study_in_thread(FOLLOWUP, tmp_path_factory.mktemp("consent-followup")) as live:
        yield live


@pytest.fixture(scope="module")
def artifacts(artifacts_dir: Path) -> Path:
    folder = artifacts_dir / "consent"
    folder.mkdir(exist_ok=True)
    return folder


def shoot(page: Page, folder: Path, name: str) -> None:
    page.screenshot(path=folder / f"{name}.png", full_page=True)


def consent_text(page: Page) -> str:
    return page.locator("#consent-title").locator("xpath=..").inner_text()


def enrol_into(
    group: str, visitors: Callable[..., Page], server: LiveServer, viewport: ViewportSize
) -> Page:
    """A new participant of ``group``, who consents on the consent page."""
    for attempt in range(MAX_ENROLMENTS):
        page = visitors(viewport)
        external_id = f"consent-{group}-{viewport['width']}-{attempt}"
        page.goto(server.url(f"/?PROLIFIC_PID={external_id}"))
        page.get_by_label("I have read the information above").check()
        page.get_by_role("button", name="Start the study").click()
        page.wait_for_url(server.url("/instructions"))
        (row,) = server.query('SELECT "group" FROM participant WHERE external_id = ?', external_id)
        if row["group"] == group:
            return page
        page.context.close()
    pytest.fail(f"no participant was assigned to {group!r} in {MAX_ENROLMENTS} enrolments")


@pytest.mark.parametrize("viewport", [LAPTOP, PHONE], ids=["laptop", "phone"])
def test_the_consent_of_an_actions_study_describes_its_trials_and_the_feedback_everyone_gets(
    followup: LiveServer, visitors: Callable[..., Page], artifacts: Path, viewport: ViewportSize
) -> None:
    page = visitors(viewport)
    page.goto(followup.url("/?PROLIFIC_PID=consent-reader&STUDY_ID=s-1"))
    text = consent_text(page)
    assert "5 phases with 12 trials in all" in text
    assert "at each of 3 given states of the pendulum" in text
    assert "torque" in text
    assert "Phase 3 is a block of 8 trials of the same movement" in text
    assert "After every trial you see the movement the robot learnt from you" in text
    assert "one of 2 groups. In phase 3 the help you get depends on your group" in text
    assert "The actions you set and what the robot learns from them." in text
    # Nothing of the paper's task, and nothing of the help only one group gets.
    for other in ("moments", "via point", "an angle and a speed", "once per phase", "ptimal"):
        assert other not in text, other
    # What is stored is said: the recruiter's id and the link's other parameters, by name.
    assert "consent-reader" in text
    assert "The other parameters of the link you came from (STUDY_ID)" in text
    assert "anonymous" not in text
    shoot(page, artifacts, f"01-followup-consent-{viewport['width']}")


@pytest.mark.parametrize("viewport", [LAPTOP, PHONE], ids=["laptop", "phone"])
def test_the_walk_through_practises_a_torque_and_tells_only_the_groups_own_feedback(
    followup: LiveServer, visitors: Callable[..., Page], artifacts: Path, viewport: ViewportSize
) -> None:
    for group in ("target", "control"):
        page = enrol_into(group, visitors, followup, viewport)
        step = page.locator("[data-step]:not([hidden])")
        step.get_by_role("button", name="Next").click()
        expect(page.get_by_role("heading", name="Set an action")).to_be_visible()
        expect(page.locator("#practice-points")).to_have_count(0)  # no via point to practise
        next_button = step.get_by_role("button", name="Next")
        expect(next_button).to_be_disabled()
        torque = page.get_by_role("slider", name="Torque")
        torque.focus()
        for _ in range(30):  # 3.0 N·m: not yet the task's 5.0
            page.keyboard.press("ArrowRight")
        expect(page.locator("#action-u-readout")).to_have_text("3.0 N·m")
        expect(next_button).to_be_disabled()
        for _ in range(25):
            page.keyboard.press("ArrowRight")
        expect(page.locator("#action-u-readout")).to_have_text("5.5 N·m")
        expect(page.locator("#task-action")).to_have_class("task is-done")
        shoot(page, artifacts, f"02-{group}-practice-{viewport['width']}")
        next_button.click()

        expect(page.get_by_role("heading", name="Your task")).to_be_visible()
        task = page.locator("[data-step]:not([hidden])").inner_text()
        assert "5 phases with 12 trials in all. In each trial:" in task
        assert "At each of the 3 states shown" in task
        assert "Phase 3 is a block of 8 trials" in task
        assert "After every trial you see the movement the robot learnt from you" in task
        assert "via point" not in task and "once per phase" not in task
        shoot(page, artifacts, f"03-{group}-task-{viewport['width']}")
        if group == "target":
            assert "In phase 3 you confirm your action at each state with “Confirm this" in task
            assert "the optimal action at that state is then shown beside yours" in task
        else:
            # Not a word of the target group's help anywhere in the control group's page.
            html = page.content()
            assert "ptimal" not in html and "Confirm" not in html
        page.get_by_role("link", name="Start phase 1").click()
        page.wait_for_url(followup.url("/study"))


def test_the_study_files_contact_ethics_reference_duration_and_data_handling_appear(
    tmp_path_factory: pytest.TempPathFactory, visitors: Callable[..., Page], artifacts: Path
) -> None:
    folder = tmp_path_factory.mktemp("consent-lines")
    with serving_study_in_thread(study_with(CONSENT_LINES, folder), folder) as server:
        for viewport in (LAPTOP, PHONE):
            page = visitors(viewport)
            page.goto(server.url("/"))
            expect(page.locator("#consent-contact")).to_have_text(
                "If you have a question about this study, before or after taking part, "
                "contact Dr. Ada Example, ada.example@lab.example.org."
            )
            expect(page.locator("#consent-ethics")).to_contain_text("UREC 2026/114")
            expect(page.locator("#consent-duration")).to_have_text(
                "Taking part takes about 35 minutes."
            )
            expect(page.locator("#consent-data-handling")).to_have_text(
                "The data are kept on the university's servers for ten years, then deleted."
            )
            # The default's description stays beside the lab's lines.
            expect(page.get_by_role("heading", name="What you will do")).to_be_visible()
            shoot(page, artifacts, f"04-consent-lines-{viewport['width']}")


def test_a_labs_own_consent_text_replaces_the_default(
    tmp_path_factory: pytest.TempPathFactory, visitors: Callable[..., Page], artifacts: Path
) -> None:
    folder = tmp_path_factory.mktemp("consent-text")
    with serving_study_in_thread(study_with(LAB_TEXT, folder), folder) as server:
        page = visitors(LAPTOP)
        page.goto(server.url("/?PROLIFIC_PID=lab-text-1"))
        lab = page.locator("#consent-text")
        expect(lab.locator("p")).to_have_text(
            [
                "This is the Example Lab's information sheet for the pendulum study.",
                "You will set torques on a pendulum for about half an hour. Your answers are "
                "kept for ten years.",
            ]
        )
        # A list of the text is a list; its markup is the lab's words, shown as written.
        expect(lab.locator("li")).to_have_text(
            ["You can stop at any time.", "<b>Nothing</b> you do here is graded."]
        )
        expect(page.get_by_role("heading", name="What you will do")).to_have_count(0)
        expect(page.get_by_role("heading", name="What is recorded")).to_have_count(0)
        expect(page.locator("p.lead")).to_have_count(0)
        # What teachlab adds under any text: the recruiter id it stores, whom to ask.
        expect(page.locator("#consent-external-id")).to_contain_text("lab-text-1")
        expect(page.locator("#consent-contact").get_by_role("link")).to_have_attribute(
            "href", "mailto:study-team@lab.example.org"
        )
        shoot(page, artifacts, "05-lab-text-1366")
        page.get_by_label("I have read the information above").check()
        page.get_by_role("button", name="Start the study").click()
        page.wait_for_url(server.url("/instructions"))
