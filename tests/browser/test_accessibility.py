"""Every page a participant or the experimenter sees passes axe-core's WCAG 2 A and AA rules.

axe-core (bundled by axe-playwright-python) runs in Chromium on each page, in each state a
person meets it, for every study file shipped in studies/: the consent page (and its
message when the box is not ticked), each step of the instructions, a trial that is not
guided (and its confirmation dialog), a guided trial with its score shown, an actions
trial with an optimal action shown and the replay after a trial (where the study gives
them: studies/followup.toml), the completion page; the experimenter's sign-in form (and its
refusal), dashboard, a participant's page, the analysis page and a preview's trial with its
preview bar. Each is checked at laptop and at phone size, and no rule of the tags WCAG_TAGS
(axe_check.py) may be violated. Screenshots of every check go to
test-artifacts/accessibility/<study>/.

The API documentation (/docs) is left out: it is Swagger UI, third-party markup and style
sheets that teachlab serves but does not write.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from axe_check import run_axe
from live_site import LiveServer, serving, with_short_days
from playwright.sync_api import Page, ViewportSize, expect

from app.bots.answers import random_answers
from app.design import StudyDesign, default_design, load_design
from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

STUDIES_DIR = Path(__file__).resolve().parents[2] / "studies"
STUDY_FILES = sorted(STUDIES_DIR.glob("*.toml"))
VIEWPORTS: dict[str, ViewportSize] = {
    "laptop": {"width": 1280, "height": 800},
    "phone": {"width": 390, "height": 844},
}
# Completed participants of each group, so that every chart and table has data to show.
COMPLETED_PER_GROUP = 1
# The machine is shared: allow for slow answers rather than fail on a busy moment.
LIVE_UPDATE_MS = 20_000


@dataclass(frozen=True)
class StudySite:
    """A server running one study file's design."""

    name: str
    design: StudyDesign
    server: LiveServer


@pytest.fixture(
    scope="module",
    params=[pytest.param(path, marks=pytest.mark.study_file(path)) for path in STUDY_FILES],
    ids=lambda path: path.stem,
)
def site(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[StudySite]:
    """The study file's site: the session's server when the file is the built-in design
    (studies/paper.toml), else a server of its own for this module."""
    study_file: Path = request.param
    design = load_design(study_file)
    if design == default_design():
        yield StudySite(study_file.stem, design, request.getfixturevalue("live_server"))
        return
    folder = tmp_path_factory.mktemp(f"study-{study_file.stem}")
    served = with_short_days(study_file, folder) if design.sessions else study_file
    with serving(folder, TEACHLAB_STUDY_FILE=str(served)) as server:
        yield StudySite(study_file.stem, design, server)


# --- participants made through the API --------------------------------------------------------


@dataclass
class ApiParticipant:
    """A participant driven through the study's API, as the pilot's bots are."""

    id: int
    group: str
    token: str
    client: httpx.Client

    def state(self) -> dict[str, Any]:
        """Where the participant is, past the questionnaires and the breaks between sessions
        that stand before the next trial (answered at random, waited out)."""
        while True:
            response = self.client.get("/api/participants/me")
            assert response.status_code == 200, response.text
            state: dict[str, Any] = response.json()
            step = state["step"]
            if step is None or step["kind"] not in ("questionnaire", "wait"):
                return state
            if step["kind"] == "wait":
                opens_at = datetime.fromisoformat(step["opens_at"])
                time.sleep(max(0.0, (opens_at - datetime.now(UTC)).total_seconds()) + 0.05)
                continue
            answers = random_answers(step["items"], np.random.default_rng(self.id))
            path = f"/api/participants/me/questionnaires/{step['name']}"
            answered = self.client.post(path, json={"answers": answers})
            assert answered.status_code == 201, answered.text

    def submit(self, state: dict[str, Any], design: StudyDesign, *, go_on: bool = True) -> None:
        """Submit the current trial: via points, or actions at its given states (each
        confirmed first where the optimal action is shown); then go on from its replay,
        where it has one, unless ``go_on`` is False (left at the replay)."""
        phase, trial, feedback = state["phase"], state["trial"], state["feedback"]
        body: dict[str, Any] = {"phase": phase, "trial": trial}
        if state["demonstration"] == "actions":
            body["actions"] = _actions(design, state)
            for index, action in enumerate(body["actions"] if "optimal_action" in feedback else []):
                reveal = {"phase": phase, "trial": trial, "index": index, "action": action}
                shown = self.client.post("/api/participants/me/optimal-action", json=reveal)
                assert shown.status_code == 200, shown.text
        else:
            body["points"] = _points(design, phase)
        response = self.client.post("/api/participants/me/demonstrations", json=body)
        assert response.status_code == 201, response.text
        if go_on and "replay" in feedback:
            path = f"/api/participants/me/trials/{phase}/{trial}/continue"
            going_on = self.client.post(path)
            assert going_on.status_code == 201, going_on.text

    def check_score(self, design: StudyDesign) -> None:
        points = _points(design, self.state()["phase"])
        response = self.client.post("/api/participants/me/score", json={"points": points})
        assert response.status_code == 200, response.text

    def advance_until(self, design: StudyDesign, wanted: Callable[[dict[str, Any]], bool]) -> bool:
        """Submit trials until the current one is ``wanted`` (of its /me); False if none is."""
        state = self.state()
        while not state["completed"]:
            if wanted(state):
                return True
            self.submit(state, design)
            state = self.state()
        return False

    def complete(self, design: StudyDesign) -> None:
        state = self.state()
        while not state["completed"]:
            self.submit(state, design)
            state = self.state()


def _points(design: StudyDesign, phase: int) -> list[dict[str, float]]:
    """Via points inside the box, different from each other, spread wider in later phases
    (so that the analysis has changes to draw)."""
    n = design.points_per_trial
    spread = min(1.0, 0.3 + 0.12 * phase)
    if design.robot == "arm":
        # Around the workspace's quarter disc, inside the reach, velocities in the box.
        return [
            {
                "px": (0.4 + 1.2 * spread) * math.cos(math.pi / 2 * (i + 0.5) / n),
                "py": (0.4 + 1.2 * spread) * math.sin(math.pi / 2 * (i + 0.5) / n),
                "pxd": design.v_max * (0.5 - i / n) * 0.8,
                "pyd": design.v_max * (i / n - 0.3) * 0.8,
            }
            for i in range(n)
        ]
    return [
        {
            "q": spread * (math.pi * (i + 1) / (n + 1) - math.pi / 2),
            "qd": design.v_max * (0.5 - i / n) * 0.8,
        }
        for i in range(n)
    ]


def _actions(design: StudyDesign, state: dict[str, Any]) -> list[Any]:
    """An action inside the trial's bound at each given state, different from each other and
    from phase to phase: a torque for the pendulum, a force for the arm."""
    bound, phase = state["action_bound"], state["phase"]
    shares = [0.6 * math.sin(phase + 2 * i + 1) for i in range(len(state["given_states"]))]
    if design.robot == "arm":
        return [{"fx": bound * share, "fy": -bound * share / 2} for share in shares]
    return [round(bound * share, 1) for share in shares]


def _enrol(server: LiveServer, external_id: str) -> ApiParticipant:
    # Long enough for the first submission of a study whose index needs the machine
    # teacher's optimum searched (the arm's: seconds, more on a busy machine).
    client = httpx.Client(base_url=server.base_url, timeout=120.0)
    response = client.post("/api/participants", json={"external_id": external_id, "consent": True})
    assert response.status_code == 201, response.text
    token = response.json()["token"]
    client.headers["Authorization"] = f"Bearer {token}"
    client.cookies.clear()
    (row,) = server.query('SELECT id, "group" FROM participant WHERE external_id = ?', external_id)
    return ApiParticipant(row["id"], row["group"], token, client)


@dataclass
class Cast:
    """The participants whose pages are checked, and the finished ones behind the charts."""

    unguided: ApiParticipant
    guided: ApiParticipant | None
    # At a trial that shows the optimal action, and at the replay of a submitted trial.
    shown_optimal: ApiParticipant | None = None
    at_replay: ApiParticipant | None = None
    finished: list[ApiParticipant] = field(default_factory=list)


def _gives(site: StudySite, kind: str) -> bool:
    return any(kind in kinds for phase in site.design.phases for kinds in phase.feedback.values())


def _someone_at(
    site: StudySite, name: str, wanted: Callable[[dict[str, Any]], bool]
) -> ApiParticipant:
    """A new participant whose current trial is ``wanted``. Groups come in permuted blocks,
    so two blocks hold every group."""
    for attempt in range(2 * site.design.block_size):
        participant = _enrol(site.server, f"a11y-{site.name}-{name}-{attempt}")
        if participant.advance_until(site.design, wanted):
            return participant
        participant.client.close()
    pytest.fail(f"no participant reached a trial wanted for {name}")


def _someone_at_a_replay(site: StudySite) -> ApiParticipant:
    """A new participant who has submitted their first trial with the replay and not gone on."""
    participant = _someone_at(site, "replay", lambda state: "replay" in state["feedback"])
    participant.submit(participant.state(), site.design, go_on=False)
    return participant


@pytest.fixture(scope="module")
def cast(site: StudySite) -> Iterator[Cast]:
    unguided = _someone_at(site, "unguided", lambda state: not state["guided"])
    guided = None
    if _gives(site, "score"):
        guided = _someone_at(site, "guided", lambda state: state["guided"])
        guided.check_score(site.design)  # a score check for the experimenter's page to list
    cast = Cast(unguided, guided)
    if _gives(site, "optimal_action"):
        cast.shown_optimal = _someone_at(
            site, "optimal", lambda state: "optimal_action" in state["feedback"]
        )
    if _gives(site, "replay"):
        cast.at_replay = _someone_at_a_replay(site)
    started: list[ApiParticipant] = []  # the rest only started: their group had enough
    done: dict[str, int] = dict.fromkeys(site.design.groups, 0)
    while min(done.values()) < COMPLETED_PER_GROUP:
        participant = _enrol(site.server, f"a11y-{site.name}-more-{len(started)}")
        started.append(participant)
        if done[participant.group] < COMPLETED_PER_GROUP:
            participant.complete(site.design)
            done[participant.group] += 1
            cast.finished.append(participant)
    yield cast
    for participant in [unguided, guided, cast.shown_optimal, cast.at_replay, *started]:
        if participant is not None:
            participant.client.close()


# --- checking a page --------------------------------------------------------------------------


@dataclass
class Checker:
    """Runs axe on a page at every viewport, saving a screenshot of each; collects what fails."""

    folder: Path
    failures: list[str] = field(default_factory=list)

    def check(self, page: Page, name: str) -> None:
        start = page.viewport_size
        for size, viewport in VIEWPORTS.items():
            page.set_viewport_size(viewport)
            results = run_axe(page)
            page.screenshot(path=self.folder / f"{name}-{size}.jpg", full_page=True)
            if results.violations_count:
                self.failures.append(f"{name} at {size} size: {results.generate_report()}")
        if start is not None:
            page.set_viewport_size(start)

    def assert_clean(self) -> None:
        assert not self.failures, "\n\n".join(self.failures)


@pytest.fixture
def checker(site: StudySite, artifacts_dir: Path) -> Checker:
    folder = artifacts_dir / "accessibility" / site.name
    folder.mkdir(parents=True, exist_ok=True)
    return Checker(folder)


def _as_participant(visitors: Callable[..., Page], site: StudySite, who: ApiParticipant) -> Page:
    page = visitors()
    page.context.add_cookies(
        [{"name": PARTICIPANT_COOKIE, "value": who.token, "url": site.server.base_url}]
    )
    return page


def _set_slider(page: Page, selector: str, value: float) -> None:
    """Put a range input at ``value`` as a drag would (its input event included)."""
    page.eval_on_selector(
        selector,
        "(slider, value) => { slider.value = String(value);"
        " slider.dispatchEvent(new Event('input', { bubbles: true })); }",
        value,
    )


# --- the participant's pages ------------------------------------------------------------------


def test_the_participant_pages_pass_the_wcag_rules(
    site: StudySite, cast: Cast, visitors: Callable[..., Page], checker: Checker
) -> None:
    server = site.server
    page = visitors()
    page.goto(server.url(f"/?PROLIFIC_PID=a11y-{site.name}-consent"))
    page.get_by_role("button", name="Start the study").click()
    expect(page.locator("#consent-error")).to_be_visible()  # the box is not ticked yet
    checker.check(page, "01-consent")

    page.get_by_label("I have read the information above").check()
    page.get_by_role("button", name="Start the study").click()
    if site.design.questionnaires_after(0):
        page.wait_for_url(server.url("/questionnaire"))
        checker.check(page, "01-questionnaire")
        _answer_in_page(page, server)
        page.goto(server.url("/instructions"))
    page.wait_for_url(server.url("/instructions"))
    step = page.locator("[data-step]:not([hidden])")
    expect(step.get_by_role("button", name="Replay")).to_be_enabled()
    checker.check(page, "02-instructions-robot")
    step.get_by_role("button", name="Next").click()
    if site.design.has_actions_phase:  # a study of actions practises an action
        if site.design.robot == "arm":
            page.fill("#action-fy", "4")
        else:
            _set_slider(page, "#action-u", 8)
        expect(page.locator("#task-action")).to_have_class("task is-done")  # Next is enabled
        checker.check(page, "03-instructions-action")
    else:
        if site.design.robot == "arm":
            _set_slider(page, "#px-1", 1.6)
            _set_slider(page, "#pyd-1", 1.2)
        else:
            _set_slider(page, "#q-1", 90)
            _set_slider(page, "#qd-1", -2)
        expect(page.locator("#task-velocity")).to_have_class("task is-done")  # Next is enabled
        checker.check(page, "03-instructions-via-point")
    step.get_by_role("button", name="Next").click()
    checker.check(page, "04-instructions-task")

    trial = _as_participant(visitors, site, cast.unguided)
    trial.goto(server.url("/study"))
    expect(trial.get_by_role("button", name="Replay the movement")).to_be_enabled()
    checker.check(trial, "05-trial")
    by_actions = site.design.phases[cast.unguided.state()["phase"] - 1].demonstration == "actions"
    submit = "Submit my actions" if by_actions else "Submit my via points"
    trial.get_by_role("button", name=submit).click()
    expect(trial.locator("#confirm-dialog")).to_be_visible()
    checker.check(trial, "06-trial-confirm")
    trial.keyboard.press("Escape")

    if cast.shown_optimal is not None:
        shown = _as_participant(visitors, site, cast.shown_optimal)
        shown.goto(server.url("/study"))
        shown.get_by_role("button", name="Confirm this action").click()
        expect(shown.locator("#state-description")).to_contain_text(
            "The optimal action here: ", timeout=LIVE_UPDATE_MS
        )
        checker.check(shown, "07-trial-optimal-action")

    if cast.at_replay is not None:
        replay = _as_participant(visitors, site, cast.at_replay)
        replay.goto(server.url("/replay"))
        expect(replay.get_by_role("button", name="Replay", exact=True)).to_be_enabled(
            timeout=LIVE_UPDATE_MS
        )
        checker.check(replay, "07-replay")

    if cast.guided is not None:
        guided = _as_participant(visitors, site, cast.guided)
        guided.goto(server.url("/study"))
        guided.get_by_role("button", name="Check score").click()
        score = guided.locator("#score-value")
        expect(score).to_have_text(re.compile(r"\d"), timeout=LIVE_UPDATE_MS)
        checker.check(guided, "07-trial-guided-score")

    if site.design.completion_url is None:  # else the recruiter's site thanks them
        done = _as_participant(visitors, site, cast.finished[0])
        done.goto(server.url("/done"))
        expect(done.locator("#completion-code")).to_be_visible()
        checker.check(done, "08-done")
    checker.assert_clean()


def _answer_in_page(page: Page, server: LiveServer) -> None:
    """Submit the questionnaires due with the page's own cookie (their page is checked)."""
    rng = np.random.default_rng(0)
    while (step := page.request.get(server.url("/api/participants/me")).json()["step"])[
        "kind"
    ] == "questionnaire":
        answers = {"answers": random_answers(step["items"], rng)}
        path = f"/api/participants/me/questionnaires/{step['name']}"
        posted = page.request.post(server.url(path), data=answers)
        assert posted.status == 201, posted.text()


# --- the experimenter's pages -----------------------------------------------------------------


@pytest.mark.expected_failure("POST", "/admin/login", 401)  # the refusal is checked too
def test_the_experimenter_pages_pass_the_wcag_rules(
    site: StudySite, cast: Cast, visitors: Callable[..., Page], checker: Checker
) -> None:
    server = site.server
    page = visitors()
    page.goto(server.url("/admin/login"))
    page.fill("#token", "not-the-token")
    page.click("button[type=submit]")
    expect(page.get_by_role("alert")).to_be_visible()
    checker.check(page, "21-sign-in")
    page.fill("#token", server.admin_token)
    page.click("button[type=submit]")
    page.wait_for_url(server.url("/admin"))

    expect(page.locator("#live-status")).to_contain_text("Live", timeout=LIVE_UPDATE_MS)
    expect(page.locator("#chart-e_rmse .mark").first).to_be_visible(timeout=LIVE_UPDATE_MS)
    checker.check(page, "22-dashboard")

    shown = cast.guided or cast.unguided
    page.goto(server.url(f"/admin/participants/{shown.id}"))
    expect(page.get_by_role("heading", name=f"Participant #{shown.id}")).to_be_visible()
    checker.check(page, "23-participant")

    page.goto(server.url("/admin/analysis"))
    expect(page.locator("#comparison-chart .mark").first).to_be_visible(timeout=LIVE_UPDATE_MS)
    page.locator("img.figure").wait_for()
    page.wait_for_function("document.querySelector('img.figure').complete")
    checker.check(page, "24-analysis")

    # Preview as a group that gets feedback on the trial page somewhere (the score, or the
    # optimal action): its bar, and a jump to that phase, where that group sees it.
    group, phase, kinds = next(
        (group, number, kinds)
        for number, trial in enumerate(site.design.phases, start=1)
        for group, kinds in trial.feedback.items()
        if {"score", "optimal_action"} & set(kinds)
    )
    page.goto(server.url("/admin"))
    page.get_by_role("button", name=f"Preview as {group}").click()
    # A study that asks questions first (retention.toml) opens the preview on them, as it
    # does a participant; so does a jump past them.
    page.wait_for_url(re.compile(r"/(instructions|questionnaire)$"))
    bar = page.get_by_role("complementary", name=f"Preview as {group}")
    expect(bar).to_be_visible()
    bar.get_by_label("Jump to").select_option(str(phase))
    bar.get_by_role("button", name="Go").click()
    page.wait_for_url(re.compile(r"/(study|questionnaire)$"))
    if page.url.endswith("/study"):
        feedback = "Check score" if "score" in kinds else "Confirm this action"
        expect(page.get_by_role("button", name=feedback)).to_be_visible()
    expect(page.get_by_label("Jump to")).to_have_value(str(phase))
    checker.check(page, "25-preview-guided-trial")  # the bar, on the page axe checks most
    checker.assert_clean()
