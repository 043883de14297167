"""A questionnaire in the browser: answered with the keyboard alone, at laptop and phone size.

The study (tests/questionnaire_study.py) asks a questionnaire of every item kind before the
first phase. The participant answers it with keys only, reloads half-way (the draft comes
back), gives a bad answer (its message appears at its question) and goes on to the
instructions. axe-core checks the page (WCAG 2 A and AA) before and after the refusal.

Submitted with answers missing, the questionnaire names every one of them at once, at its
question and in a list above the Submit button, focuses the first, and sends no request the
server would refuse; each message goes as its question is answered.

A likert of more than five points (NASA-TLX's 21, a 7-point scale; a study of this module's own)
is one row of ticks with its end labels under its two ends, on a laptop and on a phone.
"""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from axe_check import assert_no_violation
from live_site import LiveServer, serving, serving_study_in_thread
from playwright.sync_api import Page, ViewportSize, expect
from questionnaire_study import write_study

pytestmark = pytest.mark.browser

LAPTOP: ViewportSize = {"width": 1280, "height": 800}
PHONE: ViewportSize = {"width": 390, "height": 844}
# The machine is shared: allow for a slow answer rather than fail on a busy moment.
DRAFT_TIMEOUT_S = 20.0


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("questionnaire-site")
    with serving(folder, TEACHLAB_STUDY_FILE=str(write_study(folder))) as live:
        yield live


def saved_draft(server: LiveServer, participant_id: int, expected: dict) -> None:
    """Wait until the server holds ``expected`` as the participant's draft."""
    deadline = time.monotonic() + DRAFT_TIMEOUT_S
    held = None
    while time.monotonic() < deadline:
        rows = server.query(
            "SELECT answers FROM questionnaire_draft WHERE participant_id = ?", participant_id
        )
        held = json.loads(rows[0]["answers"]) if rows else None
        if held == expected:
            return
        time.sleep(0.2)
    pytest.fail(f"the draft {expected} was not saved; the server has {held}")


@pytest.mark.parametrize("viewport", [LAPTOP, PHONE], ids=["laptop", "phone"])
def test_a_questionnaire_is_answered_with_the_keyboard(
    visitors: Callable[..., Page], server: LiveServer, viewport: ViewportSize, artifacts_dir: Path
) -> None:
    page = visitors(viewport)
    external_id = f"keyboard-{viewport['width']}"
    page.goto(server.url(f"/?participant={external_id}"))
    page.get_by_label("I have read the information above").focus()
    page.keyboard.press("Space")
    page.keyboard.press("Tab")
    page.keyboard.press("Enter")
    page.wait_for_url(server.url("/questionnaire"))
    (row,) = server.query("SELECT id FROM participant WHERE external_id = ?", external_id)
    expect(page.get_by_role("heading", name="About you")).to_be_visible()
    assert_no_violation(page)

    # Radios: arrow keys move the choice within the group; checkboxes: Space ticks.
    hand = page.get_by_role("group", name="Which hand do you write with?")
    hand.get_by_role("radio", name="Right").focus()
    page.keyboard.press("ArrowDown")
    expect(hand.get_by_role("radio", name="Left")).to_be_checked()
    page.keyboard.press("Tab")  # to the first checkbox
    page.keyboard.press("Space")
    expect(page.get_by_role("checkbox", name="Python")).to_be_checked()
    page.keyboard.press("Tab")
    page.keyboard.press("Tab")
    page.keyboard.press("Space")
    expect(page.get_by_role("checkbox", name="None of these")).to_be_checked()
    # The empty text box is in the draft as the page holds it.
    draft = {"hand": "Left", "languages": ["Python", "None of these"], "remark": ""}
    saved_draft(server, row["id"], draft)

    page.reload()  # a reload half-way keeps every answer given
    expect(page.get_by_role("radio", name="Left")).to_be_checked()
    expect(page.get_by_role("checkbox", name="None of these")).to_be_checked()
    expect(page.get_by_role("checkbox", name="C", exact=True)).not_to_be_checked()

    robots = page.get_by_role("group", name="How much experience do you have with robots?")
    robots.get_by_role("radio", name="None").focus()  # 1, the low end
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowRight")
    expect(robots.get_by_role("radio", name="3")).to_be_checked()
    age = page.get_by_label("How old are you?")
    age.focus()
    page.keyboard.type("17")
    page.keyboard.press("Enter")  # 17 is below the bounds: the page says so, sends nothing
    error = page.locator("#item-age-error")
    expect(error).to_have_text("Please check this answer: it is not one the question accepts.")
    expect(age).to_be_focused()
    expect(age).to_have_attribute("aria-invalid", "true")
    assert_no_violation(page)
    page.screenshot(path=artifacts_dir / f"questionnaire-refused-{viewport['width']}.jpg")

    page.keyboard.press("Backspace")
    page.keyboard.press("Backspace")
    page.keyboard.type("42")
    page.keyboard.press("Enter")
    page.wait_for_url(server.url("/instructions"))
    (stored,) = server.query(
        "SELECT answers FROM questionnaire_response WHERE participant_id = ?", row["id"]
    )
    assert json.loads(stored["answers"]) == {
        "hand": "Left",
        "languages": ["Python", "None of these"],
        "robots": 3,
        "age": 42,
    }  # the optional remark left empty is no answer


def _consent(page: Page, server: LiveServer, external_id: str) -> None:
    page.goto(server.url(f"/?participant={external_id}"))
    page.get_by_label("I have read the information above").check()
    page.get_by_role("button", name="Start the study").click()
    page.wait_for_url(server.url("/questionnaire"))


@pytest.mark.parametrize("viewport", [LAPTOP, PHONE], ids=["laptop", "phone"])
def test_every_missing_answer_is_named_at_once_and_the_first_focused(
    visitors: Callable[..., Page], server: LiveServer, viewport: ViewportSize, artifacts_dir: Path
) -> None:
    page = visitors(viewport)
    _consent(page, server, f"missing-{viewport['width']}")
    submit = page.get_by_role("button", name="Submit the answers")
    summary = page.locator("#form-error")
    required = ["hand", "languages", "robots", "age"]  # the remark is optional
    texts = [
        "Which hand do you write with?",
        "Which programming languages have you used?",
        "How much experience do you have with robots?",
        "How old are you?",
    ]

    submit.click()  # nothing answered: no request, every missing answer named
    expect(summary).to_be_visible()
    expect(summary.locator("p")).to_have_text("Please answer these questions before you submit:")
    expect(summary.get_by_role("link")).to_have_text(texts)
    for item in required:
        expect(page.locator(f"#item-{item}-error")).to_have_text("Please answer this question.")
    expect(page.locator("#item-remark-error")).to_be_hidden()
    expect(page.get_by_role("radio", name="Right")).to_be_focused()
    expect(page.get_by_role("radio", name="Right")).to_have_attribute("aria-invalid", "true")
    assert_no_violation(page)
    page.screenshot(
        path=artifacts_dir / f"questionnaire-missing-{viewport['width']}.jpg", full_page=True
    )

    # Answered, a question's message goes, and it leaves the list; the others stay.
    page.get_by_role("radio", name="Left").check()
    expect(page.locator("#item-hand-error")).to_be_hidden()
    expect(summary.get_by_role("link")).to_have_text(texts[1:])
    summary.get_by_role("link", name=texts[3]).click()  # a link leads to its question
    expect(page.get_by_label("How old are you?")).to_be_focused()
    page.keyboard.type("17")
    page.get_by_role("checkbox", name="Python").check()
    expect(summary.get_by_role("link")).to_have_text([texts[2], texts[3]])

    submit.click()  # one missing, one out of bounds: both named, the first focused
    expect(summary.locator("p")).to_have_text(
        "Please answer or check these questions before you submit:"
    )
    expect(summary.get_by_role("link")).to_have_text([texts[2], texts[3]])
    expect(page.locator("#item-age-error")).to_have_text(
        "Please check this answer: it is not one the question accepts."
    )
    robots = page.get_by_role("group", name="How much experience do you have with robots?")
    expect(robots.get_by_role("radio", name="None")).to_be_focused()

    robots.get_by_role("radio", name="4").check()
    age = page.get_by_label("How old are you?")
    age.fill("42")
    expect(summary).to_be_hidden()  # nothing is left to say
    submit.click()
    page.wait_for_url(server.url("/instructions"))


WORKLOAD_STUDY = """
skills = ["S1"]
points_per_trial = 2

[[phases]]
skill = "S1"

[[questionnaires]]
name = "workload"
title = "How was it?"
at = "start"

[[questionnaires.items]]
name = "mental"
kind = "likert"
text = "Mental Demand: How mentally demanding was the task?"
points = 21
min = 0
max = 100
low_label = "Very Low"
high_label = "Very High"

[[questionnaires.items]]
name = "performance"
kind = "likert"
text = "Performance: How successful were you in accomplishing what you were asked to do?"
points = 21
min = 0
max = 100
low_label = "Perfect"
high_label = "Failure"

[[questionnaires.items]]
name = "agree"
kind = "likert"
text = "The task was clear."
points = 7
low_label = "Strongly disagree"
high_label = "Strongly agree"
"""

# Each likert's points, and where its end labels are: the boxes of its radio buttons, of
# its points' labels, of its two end labels and of its question, in the page's pixels.
LIKERT_BOXES = """
(fieldset) => {
  const box = (element) => {
    const r = element.getBoundingClientRect();
    return { left: r.left, right: r.right, top: r.top, bottom: r.bottom };
  };
  const ends = [...fieldset.querySelectorAll(".likert-end")];
  return {
    radios: [...fieldset.querySelectorAll("input")].map(box),
    points: [...fieldset.querySelectorAll(".likert-point")].map(box),
    low: box(ends[0]),
    high: box(ends[1]),
    question: box(fieldset),
    pageOverflow: document.documentElement.scrollWidth - window.innerWidth,
  };
}
"""


@pytest.fixture(scope="module")
def workload_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("workload-site")
    study = folder / "workload.toml"
    study.write_text(WORKLOAD_STUDY, encoding="utf-8")
    with serving_study_in_thread(study, folder) as live:
        yield live


@pytest.mark.parametrize("viewport", [LAPTOP, PHONE], ids=["laptop", "phone"])
def test_a_likert_of_many_points_is_one_row_with_its_labels_at_its_ends(
    visitors: Callable[..., Page],
    workload_server: LiveServer,
    viewport: ViewportSize,
    artifacts_dir: Path,
) -> None:
    page = visitors(viewport)
    _consent(page, workload_server, f"workload-{viewport['width']}")
    for item, points in (("mental", 21), ("performance", 21), ("agree", 7)):
        boxes = page.locator(f"#item-{item}").evaluate(LIKERT_BOXES)
        radios, low, high = boxes["radios"], boxes["low"], boxes["high"]
        assert len(radios) == points
        centres = [(r["top"] + r["bottom"]) / 2 for r in radios]
        assert max(centres) - min(centres) < 1, f"{item}: the points are not in one row"
        for left, right in itertools.pairwise(radios):
            assert left["right"] <= right["left"], f"{item}: two points overlap"
        question = boxes["question"]
        assert question["left"] <= radios[0]["left"] and radios[-1]["right"] <= question["right"]
        assert boxes["pageOverflow"] <= 0, "the page is wider than the screen"
        # The end labels at the scale's ends, not beside it on a line of their own.
        first, last = boxes["points"][0], boxes["points"][-1]
        assert abs(low["left"] - first["left"]) < 2, f"{item}: the low label is off its end"
        assert abs(high["right"] - last["right"]) < 2, f"{item}: the high label is off its end"
        assert low["top"] >= radios[0]["bottom"] and high["top"] >= radios[-1]["bottom"]
    # Each point keeps its number as its name, the end points their labels too.
    mental = page.get_by_role("group", name="Mental Demand")
    expect(mental.get_by_role("radio", name="Very Low")).to_have_value("0")
    expect(page.get_by_role("radio", name="Failure")).to_have_value("100")
    mental.get_by_role("radio", name="65").click()  # a tick is a target of its own
    expect(mental.get_by_role("radio", name="65")).to_be_checked()
    mental.get_by_role("radio", name="65").press("ArrowRight")
    expect(mental.get_by_role("radio", name="70")).to_be_checked()
    assert_no_violation(page)
    page.screenshot(
        path=artifacts_dir / f"questionnaire-likert-{viewport['width']}.jpg", full_page=True
    )
