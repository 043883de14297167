"""One participant of each group takes part in studies/arm.toml in a real browser.

One drags with the mouse on a laptop: the hand (end-effector) of each via point to its
position and the ring around it out to the tip of its velocity arrow, once past the reach
of the arm, which holds the point on it. The other uses only the keyboard on a phone
(390 x 844): the range inputs of each coordinate, also pushed past the reach. Both go
through consent, the walk-through and the six phases with five via points each; checked on
the way: the drag and the keyboard set the same inputs the drafts save (a reload keeps
them), no point lies beyond the reach, the score in the target group's P3 is the server's
for the points shown and SPEC section 6's D-efficiency of them, the confirmation lists the
points, and the database holds exactly the points the inputs showed. Screenshots go to
test-artifacts/arm-<group>/.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from live_site import LiveServer, serving
from playwright.sync_api import Page, ViewportSize, expect

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

ARM_STUDY = Path(__file__).resolve().parents[2] / "studies" / "arm.toml"
PHASES = 6
POINTS = 5
REACH = 2.0
START = (0.2, 0.3)
LAPTOP: ViewportSize = {"width": 1280, "height": 800}
PHONE: ViewportSize = {"width": 390, "height": 844}
MAX_ENROLMENTS = 5
SAVE_TIMEOUT_SECONDS = 5.0
# The first submission and score check of a study wait for the machine teacher's optimum
# of the arm's domain to be searched (seconds; far more on a busy machine).
NEXT_PAGE_MS = 90_000
COORDINATES = ("px", "py", "pxd", "pyd")
# The drawing's view (static/js/arm.js): x from VIEW_LOW to VIEW_HIGH, y from BELOW_ELBOW
# under the lowest elbow (the upper link's length below the floor) to VIEW_HIGH, fitted to
# the canvas and centred; arrows show ARROW_SECONDS of motion.
VIEW_LOW, VIEW_HIGH, BELOW_ELBOW, UPPER_LINK, ARROW_SECONDS = -0.5, 2.5, 0.12, 1.0, 0.3
# The inputs' steps and what Page Up/Down moves (a tenth of the range).
POSITION_STEP, POSITION_PAGE = 0.01, 0.2
VELOCITY_STEP, VELOCITY_PAGE = 0.05, 0.3

Point = dict[str, float]


@pytest.fixture(scope="module")
def arm_site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving(tmp_path_factory.mktemp("arm-site"), TEACHLAB_STUDY_FILE=str(ARM_STUDY)) as server:
        yield server


# --- reading and setting the inputs -----------------------------------------------------------


def shown_points(page: Page) -> list[Point]:
    """The via points the inputs show, read at once (one call, not twenty)."""
    values: dict[str, str] = page.eval_on_selector_all(
        "input[data-coordinate]",
        "inputs => Object.fromEntries(inputs.map((input) => [input.id, input.value]))",
    )
    return [
        {name: float(values[f"{name}-{i}"]) for name in COORDINATES} for i in range(1, POINTS + 1)
    ]


def shown_point(page: Page, index: int) -> Point:
    values: dict[str, str] = page.eval_on_selector_all(
        f"#via-points [data-index='{index}'] input, #practice-points [data-index='{index}'] input",
        "inputs => Object.fromEntries(inputs.map((i) => [i.dataset.coordinate, i.value]))",
    )
    return {name: float(values[name]) for name in COORDINATES}


def key_to(page: Page, selector: str, target: float, step: float, page_step: float) -> None:
    """Move a range input to ``target`` with Page Up/Down, then the arrow keys."""
    page.focus(selector)
    distance = target - float(page.input_value(selector))
    pages, rest = divmod(abs(distance) + 1e-9, page_step)
    direction = "Up" if distance > 0 else "Down"
    for _ in range(int(pages)):
        page.keyboard.press(f"Page{direction}")
    for _ in range(round(rest / step)):
        page.keyboard.press(f"Arrow{direction}")
    assert float(page.input_value(selector)) == pytest.approx(target)


def key_point(page: Page, index: int, point: Point) -> None:
    for name in COORDINATES:
        position = name in ("px", "py")
        step, page_step = (
            (POSITION_STEP, POSITION_PAGE) if position else (VELOCITY_STEP, VELOCITY_PAGE)
        )
        key_to(page, f"#{name}-{index}", point[name], step, page_step)


def on_canvas(page: Page, canvas: str, x: float, y: float) -> tuple[float, float]:
    """Where the world point (x, y) [m] is on the screen, as arm.js maps it (the canvas
    scrolled into view: a pointer acts only on what is shown)."""
    page.locator(canvas).scroll_into_view_if_needed()
    box = page.locator(canvas).bounding_box()
    assert box is not None
    low = min(VIEW_LOW, -UPPER_LINK - BELOW_ELBOW)
    across, upwards = VIEW_HIGH - VIEW_LOW, VIEW_HIGH - low
    scale = min(box["width"] / across, box["height"] / upwards)
    return (
        box["x"] + box["width"] / 2 + scale * (x - (VIEW_LOW + across / 2)),
        box["y"] + box["height"] / 2 - scale * (y - (low + upwards / 2)),
    )


def drag(page: Page, start: tuple[float, float], end: tuple[float, float]) -> None:
    page.mouse.move(*start)
    page.mouse.down()
    page.mouse.move(*end, steps=3)
    page.mouse.up()


def drag_point(page: Page, canvas: str, point: Point, to: Point) -> None:
    """Drag the hand at ``point`` to ``to``'s position, then pull its arrow out of the ring
    around the hand (where the arrow of a point at rest starts), towards ``to``'s velocity,
    and on to the tip of that velocity."""
    hand = on_canvas(page, canvas, point["px"], point["py"])
    drag(page, hand, on_canvas(page, canvas, to["px"], to["py"]))
    box = page.locator(canvas).bounding_box()
    assert box is not None
    ring = 1.4 * max(10.0, 0.032 * min(box["width"], box["height"]))
    placed = on_canvas(page, canvas, to["px"], to["py"])
    tip = on_canvas(
        page,
        canvas,
        to["px"] + ARROW_SECONDS * to["pxd"],
        to["py"] + ARROW_SECONDS * to["pyd"],
    )
    length = math.hypot(tip[0] - placed[0], tip[1] - placed[1])
    grip = (
        placed[0] + ring * (tip[0] - placed[0]) / length,
        placed[1] + ring * (tip[1] - placed[1]) / length,
    )
    drag(page, grip, tip)


def assert_close(shown: Point, wanted: Point, tolerance: dict[str, float]) -> None:
    for name in COORDINATES:
        assert shown[name] == pytest.approx(wanted[name], abs=tolerance[name]), (name, shown)


# What a drag can hit: a pixel is about 0.01 m, and the arrow's tip 0.01 / 0.3 m/s.
DRAG_TOLERANCE = {"px": 0.015, "py": 0.015, "pxd": 0.06, "pyd": 0.06}


# Five via points spread over the workspace with velocities at the box's corners, so that
# the guided score is well above 0: (px, py, pxd, pyd). Each lands away from the start of
# every point dragged after it.
SPREAD = (
    (0.1, 0.6, 1.5, -1.5),
    (0.6, 0.1, -1.5, -1.5),
    (1.3, 1.3, 1.5, 1.5),
    (0.2, 1.8, -1.5, 1.5),
    (1.8, 0.2, 1.5, -1.5),
)


def phase_points(phase: int) -> list[Point]:
    """The phase's five via points, on the inputs' steps and inside the reach."""
    return [
        {"px": round(px + 0.02 * phase, 2), "py": py, "pxd": pxd, "pyd": pyd}
        for px, py, pxd, pyd in SPREAD
    ]


# --- the study's pages ------------------------------------------------------------------------


def shoot(page: Page, folder: Path, name: str) -> None:
    page.screenshot(path=folder / f"{name}.jpg", full_page=True)


def enrol_into(
    group: str, visitors: Callable[..., Page], server: LiveServer, viewport: ViewportSize
) -> tuple[Page, int]:
    """A new participant of ``group``, who consents with the keyboard."""
    for attempt in range(MAX_ENROLMENTS):
        page = visitors(viewport)
        external_id = f"arm-{group}-{attempt}"
        page.goto(server.url(f"/?PROLIFIC_PID={external_id}"))
        expect(page.locator(".lead")).to_contain_text("an arm with two links")
        page.get_by_label("I have read the information above").focus()
        page.keyboard.press("Space")
        page.keyboard.press("Tab")
        page.keyboard.press("Enter")
        page.wait_for_url(server.url("/instructions"))
        (row,) = server.query(
            'SELECT id, "group" FROM participant WHERE external_id = ?', external_id
        )
        if row["group"] == group:
            return page, row["id"]
        page.context.close()
    pytest.fail(f"no participant was assigned to {group!r} in {MAX_ENROLMENTS} enrolments")


def walk_through(page: Page, server: LiveServer, folder: Path, *, by_drag: bool) -> None:
    step = page.locator("[data-step]:not([hidden])")
    expect(step.get_by_role("heading", name="Meet the robot")).to_be_visible()
    # The first movement may wait for the arm's compiled kernels on a cold cache.
    expect(step.get_by_role("button", name="Replay")).to_be_enabled(timeout=NEXT_PAGE_MS)
    step.get_by_role("button", name="Next").click()

    expect(step.get_by_role("heading", name="What is a via point?")).to_be_visible()
    next_button = step.get_by_role("button", name="Next")
    expect(next_button).to_be_disabled()
    practice = {"px": 1.6, "py": 0.5, "pxd": 0.0, "pyd": 1.2}
    if by_drag:
        start = {"px": START[0], "py": START[1], "pxd": 0.0, "pyd": 0.0}
        drag_point(page, "#practice-canvas", start, practice)
        assert_close(shown_point(page, 1), practice, DRAG_TOLERANCE)
    else:
        key_point(page, 1, practice)
        expect(page.locator("#px-1-readout")).to_have_text("1.60 m")
        expect(page.locator("#pyd-1")).to_have_attribute("aria-valuetext", "1.20 metres per second")
    expect(page.locator("#task-position")).to_have_class("task is-done")
    expect(page.locator("#task-velocity")).to_have_class("task is-done")
    expect(next_button).to_be_enabled()
    shoot(page, folder, "01-instructions-via-point")
    next_button.click()
    step.get_by_role("link", name="Start phase 1").click()
    page.wait_for_url(server.url("/study"))


def beyond_the_reach(page: Page, *, by_drag: bool) -> None:
    """A point pushed past the reach stays on it: point 5 (on top, set already) dragged out
    past the square's far corner, or point 1's x input pushed up at a high y."""
    if by_drag:
        point = shown_point(page, POINTS)
        target = on_canvas(page, "#points-canvas", 1.9, 1.9)
        drag(page, on_canvas(page, "#points-canvas", point["px"], point["py"]), target)
        held = shown_point(page, POINTS)
        assert math.hypot(held["px"], held["py"]) == pytest.approx(REACH, abs=0.02)
        assert held["px"] == pytest.approx(held["py"], abs=0.03)  # along the drag's line
    else:
        key_to(page, "#px-1", 0.5, POSITION_STEP, POSITION_PAGE)
        key_to(page, "#py-1", 1.8, POSITION_STEP, POSITION_PAGE)
        page.focus("#px-1")
        for _ in range(10):
            page.keyboard.press("PageUp")
        held = shown_point(page, 1)
        # sqrt(2^2 - 1.8^2) = 0.8718, on the inputs' 0.01 m steps inside the reach
        assert held["px"] == pytest.approx(0.87)
    assert math.hypot(held["px"], held["py"]) <= REACH


def wait_for_saved_draft(page: Page, server: LiveServer, participant_id: int, points: list) -> None:
    wanted = [[p[name] for name in COORDINATES] for p in points]
    deadline = time.monotonic() + SAVE_TIMEOUT_SECONDS
    saved = None
    while time.monotonic() < deadline:
        rows = server.query("SELECT points FROM draft WHERE participant_id = ?", participant_id)
        saved = json.loads(rows[0]["points"]) if rows else None
        if saved == wanted:
            return
        page.wait_for_timeout(50)
    pytest.fail(f"the inputs {wanted} were not saved; the server holds {saved}")


def d_efficiency(points: list[Point]) -> float:
    """SPEC section 6's index of five points: 100 (det G / det G*)^(1/s), G = (s/N) Phibar
    Phibar^T with phibar = (px / 2, py / 2, pxd / V, pyd / V, 1) / sqrt 5 and N = s = 5, G*
    that of the machine teacher's five points."""
    from app.teaching import get_robot, machine_teacher_optimum

    def det_g(rows: list[list[float]]) -> float:
        phibar = np.array([(px / 2, py / 2, pxd / 1.5, pyd / 1.5, 1) for px, py, pxd, pyd in rows])
        phibar = phibar.T / math.sqrt(5)
        return float(np.linalg.det(phibar @ phibar.T))

    optimum = machine_teacher_optimum("arm", get_robot("arm").domain(), POINTS).points
    return 100 * (det_g([[p[n] for n in COORDINATES] for p in points]) / det_g(optimum)) ** 0.2


def check_the_score(page: Page, server: LiveServer, folder: Path) -> None:
    """The score shown is the server's for the points the inputs show, the D-efficiency of
    SPEC section 6: for points spread at full speed well on the way to 100, not near 0."""
    token = next(c["value"] for c in page.context.cookies() if c["name"] == PARTICIPANT_COOKIE)
    points = shown_points(page)
    answer = httpx.post(
        server.url("/api/participants/me/score"),
        json={"points": points},
        headers={"Authorization": f"Bearer {token}"},
    )
    assert answer.status_code == 200, answer.text
    expected = answer.json()["score"]
    assert expected == pytest.approx(d_efficiency(points), rel=1e-9)
    assert 30 < expected < 60  # spread at full speed: the square root of the ratio gave 11
    page.get_by_role("button", name="Check score").click()
    expect(page.locator("#score-value")).to_have_text(f"{expected:.1f}")
    shoot(page, folder, "13-guided-score")


def submit(page: Page, *, by_keyboard: bool) -> None:
    dialog = page.locator("#confirm-dialog")
    first = shown_point(page, 1)
    if by_keyboard:
        page.focus("#submit")
        page.keyboard.press("Enter")
    else:
        page.get_by_role("button", name="Submit my via points").click()
    expect(dialog).to_be_visible()
    expect(dialog.locator("li").first).to_have_text(
        f"Via point 1: hand at x = {first['px']:.2f} m, y = {first['py']:.2f} m, "
        f"moving at x = {first['pxd']:.2f} m/s, y = {first['pyd']:.2f} m/s"
    )
    if by_keyboard:
        page.focus("#confirm-submit")
        page.keyboard.press("Enter")
    else:
        dialog.get_by_role("button", name="Submit").click()


def teach_phase(
    page: Page, server: LiveServer, participant_id: int, phase: int, folder: Path, *, by_drag: bool
) -> list[Point]:
    """Set the phase's five points (by drag or keyboard) and submit; the points shown."""
    expect(page.locator("#phase-label")).to_have_text(f"Phase {phase} of {PHASES}")
    expect(page.get_by_role("button", name="Replay the movement")).to_be_enabled()
    wanted = phase_points(phase)
    # The points start at rest, spread apart. To save time only the guided trial (whose
    # score needs five different points) sets all five, phase 1 two whole points, the other
    # phases one point or two of its coordinates; a drag moves the points drawn last first.
    guided = page.locator("#check-score").count() > 0
    moved = POINTS if guided else 2 if phase == 1 else 1
    if by_drag:
        for index in range(POINTS, POINTS - moved, -1):
            to = wanted[index - 1]
            drag_point(page, "#points-canvas", shown_point(page, index), to)
            assert_close(shown_point(page, index), to, DRAG_TOLERANCE)
    elif moved > 1:
        for index in range(1, moved + 1):
            key_point(page, index, wanted[index - 1])
    else:
        key_to(page, f"#px-{phase - 1}", wanted[0]["px"], POSITION_STEP, POSITION_PAGE)
        key_to(page, f"#pyd-{phase - 1}", wanted[0]["pyd"], VELOCITY_STEP, VELOCITY_PAGE)
    if phase == 1:
        beyond_the_reach(page, by_drag=by_drag)
        points = shown_points(page)
        wait_for_saved_draft(page, server, participant_id, points)
        page.reload()
        expect(page.locator("#phase-label")).to_have_text(f"Phase 1 of {PHASES}")
        assert shown_points(page) == points
        shoot(page, folder, "11-phase-1")
    if guided:
        check_the_score(page, server, folder)
    points = shown_points(page)
    for point in points:
        assert math.hypot(point["px"], point["py"]) <= REACH
    submit(page, by_keyboard=not by_drag)
    return points


@pytest.mark.parametrize(
    ("group", "viewport", "by_drag"), [("target", LAPTOP, True), ("control", PHONE, False)]
)
def test_a_participant_teaches_the_arm_by_drag_or_keyboard(
    group: str,
    viewport: ViewportSize,
    by_drag: bool,
    arm_site: LiveServer,
    visitors: Callable[..., Page],
    artifacts_dir: Path,
) -> None:
    folder = artifacts_dir / f"arm-{group}"
    folder.mkdir(exist_ok=True)
    page, participant_id = enrol_into(group, visitors, arm_site, viewport)
    walk_through(page, arm_site, folder, by_drag=by_drag)

    submitted = {}
    for phase in range(1, PHASES + 1):
        # The next phase is the same address: wait for its page (the first submission may
        # wait for the arm's compiled kernels on a cold cache).
        expect(page.locator("#phase-label")).to_have_text(
            f"Phase {phase} of {PHASES}", timeout=NEXT_PAGE_MS
        )
        submitted[phase] = teach_phase(
            page, arm_site, participant_id, phase, folder, by_drag=by_drag
        )
    page.wait_for_url(arm_site.url("/done"), timeout=NEXT_PAGE_MS)
    shoot(page, folder, "20-done")

    rows = arm_site.query(
        "SELECT phase, guided, points FROM submission WHERE participant_id = ? ORDER BY phase",
        participant_id,
    )
    assert [row["phase"] for row in rows] == list(range(1, PHASES + 1))
    for row in rows:
        assert bool(row["guided"]) == (group == "target" and row["phase"] == 3)
        stored = json.loads(row["points"])
        assert stored == [[p[name] for name in COORDINATES] for p in submitted[row["phase"]]]
