"""The arm's trial page in a browser, as a participant first sees and edits it
(studies/arm.toml): the via points' handles start apart, each in view, one covered by
another keeps an outline and a tag, a slow arrow shows outside its handle, and a point near
the base draws its elbow inside the drawing; a position input pushed past the arm's reach
says so beside it and is held only while out of reach; on a phone the drawing stays in view
while the sliders of a point are edited. No test here depends on the score."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from live_site import LiveServer, serving_study_in_thread
from playwright.sync_api import Page, ViewportSize, expect

from app.routes.api import PARTICIPANT_COOKIE

pytestmark = pytest.mark.browser

ARM_STUDY = Path(__file__).resolve().parents[2] / "studies" / "arm.toml"
LAPTOP: ViewportSize = {"width": 1366, "height": 900}
PHONE: ViewportSize = {"width": 390, "height": 844}
POINTS = 5
REACH = 2.0
UPPER_LINK = 1.0
# static/js/arm.js's view: x from -0.5 m to 2.5 m, y from below the lowest elbow to 2.5 m,
# fitted to the canvas and centred; the handle's radius; an arrow shows 0.3 s of motion.
VIEW_LOW, VIEW_HIGH, BELOW_ELBOW = -0.5, 2.5, 0.12
ARROW_SECONDS = 0.3
# The first page of the study may wait for the arm's compiled kernels on a cold cache.
FIRST_PAGE_MS = 90_000

Pixel = tuple[int, int, int]


@pytest.fixture(scope="module")
def arm_site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    folder = tmp_path_factory.mktemp("arm-drawing")
    with serving_study_in_thread(ARM_STUDY, folder) as server:
        yield server


def trial_page(server: LiveServer, visitors: Callable[..., Page], viewport: ViewportSize) -> Page:
    """A new participant's first trial (consent given through the API)."""
    token = httpx.post(server.url("/api/participants"), json={"consent": True}).json()["token"]
    page = visitors(viewport)
    page.context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    page.goto(server.url("/study"))
    expect(page.get_by_role("button", name="Replay the movement")).to_be_enabled(
        timeout=FIRST_PAGE_MS
    )
    return page


def positions(page: Page) -> list[tuple[float, float]]:
    values: dict[str, str] = page.eval_on_selector_all(
        "input[data-coordinate]",
        "inputs => Object.fromEntries(inputs.map((input) => [input.id, input.value]))",
    )
    return [(float(values[f"px-{i}"]), float(values[f"py-{i}"])) for i in range(1, POINTS + 1)]


def set_input(page: Page, input_id: str, value: float) -> None:
    """Move a range input as a drag of its thumb does: set it, then an input event."""
    page.eval_on_selector(
        f"#{input_id}",
        "(input, value) => { input.value = String(value);"
        " input.dispatchEvent(new Event('input', { bubbles: true })); }",
        value,
    )


class Drawing:
    """The via points' canvas as arm.js maps it, and its pixels."""

    def __init__(self, page: Page) -> None:
        self.page = page
        self.width, self.height = page.eval_on_selector(
            "#points-canvas", "canvas => [canvas.clientWidth, canvas.clientHeight]"
        )
        low = min(VIEW_LOW, -UPPER_LINK - BELOW_ELBOW)
        across, upwards = VIEW_HIGH - VIEW_LOW, VIEW_HIGH - low
        self.scale = min(self.width / across, self.height / upwards)
        self.origin = (
            self.width / 2 - self.scale * (VIEW_LOW + across / 2),
            self.height / 2 + self.scale * (low + upwards / 2),
        )
        self.handle_radius = max(10.0, 0.032 * min(self.width, self.height))

    def to_canvas(self, x: float, y: float) -> tuple[float, float]:
        return (self.origin[0] + self.scale * x, self.origin[1] - self.scale * y)

    def pixels(self) -> list[list[Pixel]]:
        """Every pixel of the canvas (CSS pixels: Playwright's pages have a ratio of 1)."""
        rows: list[list[list[int]]] = self.page.eval_on_selector(
            "#points-canvas",
            """canvas => {
              const { width, height } = canvas;
              const data = canvas.getContext("2d").getImageData(0, 0, width, height).data;
              const rows = [];
              for (let y = 0; y < height; y += 1) {
                const row = [];
                for (let x = 0; x < width; x += 1) {
                  const at = 4 * (y * width + x);
                  row.push([data[at], data[at + 1], data[at + 2]]);
                }
                rows.push(row);
              }
              return rows;
            }""",
        )
        return [[(p[0], p[1], p[2]) for p in row] for row in rows]


def point_colours(page: Page) -> list[Pixel]:
    """Each via point's colour (its fieldset's --point-colour), as RGB."""
    hexes: list[str] = page.eval_on_selector_all(
        "[data-via-point]",
        "sets => sets.map((s) => getComputedStyle(s).getPropertyValue('--point-colour').trim())",
    )
    return [(int(h[1:3], 16), int(h[3:5], 16), int(h[5:7], 16)) for h in hexes]


def near(pixel: Pixel, colour: Pixel, tolerance: int = 12) -> bool:
    return all(abs(a - b) <= tolerance for a, b in zip(pixel, colour, strict=True))


def redrawn(page: Page) -> None:
    """After a change: the drawing is redrawn in the same task as the input event."""
    page.evaluate("() => new Promise((done) => requestAnimationFrame(() => done(null)))")


# --- item: the handles -------------------------------------------------------------------------


def test_every_via_point_starts_in_view_apart_from_the_others(
    arm_site: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    page = trial_page(arm_site, visitors, LAPTOP)
    drawing = Drawing(page)
    starts = positions(page)
    centres = [drawing.to_canvas(x, y) for x, y in starts]
    for i, a in enumerate(centres):
        for b in centres[i + 1 :]:
            assert math.dist(a, b) > 2 * drawing.handle_radius, starts
    # Each handle shows its own colour: none is under another.
    pixels = drawing.pixels()
    for (x, y), colour in zip(centres, point_colours(page), strict=True):
        below_label = pixels[round(y + 0.6 * drawing.handle_radius)][round(x)]
        assert near(below_label, colour), (x, y, below_label, colour)
    page.locator("#points-canvas").screenshot(path=artifacts_dir / "arm-drawing-start.jpg")


def test_a_covered_point_keeps_a_tag_and_a_slow_arrow_shows_outside_its_handle(
    arm_site: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    page = trial_page(arm_site, visitors, LAPTOP)
    # Point 1 put under point 2, and point 3 given a slow velocity to the right.
    (x2, y2) = positions(page)[1]
    set_input(page, "px-1", x2)
    set_input(page, "py-1", y2)
    set_input(page, "pxd-3", 0.1)
    redrawn(page)
    drawing = Drawing(page)
    pixels = drawing.pixels()
    colours = point_colours(page)
    radius = drawing.handle_radius
    stack = drawing.to_canvas(x2, y2)
    # Point 1's own colour, solid, off the stack (its tag and the line to it).
    shown = sum(
        1
        for y, row in enumerate(pixels)
        for x, pixel in enumerate(row)
        if radius * 1.8 < math.dist((x, y), stack) < radius * 5 and near(pixel, colours[0], 6)
    )
    assert shown > radius**2, shown  # a tag's disc of 0.8 r is 2 r^2 pixels, its digit aside
    # Point 3's arrow (3 px long) would end under its handle: a notch shows outside it.
    x3, y3 = drawing.to_canvas(*positions(page)[2])
    tip = ARROW_SECONDS * 0.1 * drawing.scale
    assert tip < radius
    beyond = [pixels[round(y3)][round(x3 + radius + d)] for d in (2, 3, 4)]
    assert any(near(pixel, colours[2], 20) for pixel in beyond), beyond
    page.locator("#points-canvas").screenshot(path=artifacts_dir / "arm-drawing-covered.jpg")


def test_a_point_near_the_base_keeps_its_links_inside_the_drawing(
    arm_site: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    page = trial_page(arm_site, visitors, LAPTOP)
    # At (0.1, 0.1) the server's elbow branch hangs the elbow 0.66 m below the floor.
    set_input(page, "px-5", 0.1)
    set_input(page, "py-5", 0.1)
    redrawn(page)
    pixels = Drawing(page).pixels()
    white = (255, 255, 255)
    edges = pixels[0] + pixels[-1] + [row[0] for row in pixels] + [row[-1] for row in pixels]
    assert all(pixel == white for pixel in edges), [p for p in edges if p != white][:5]
    page.locator("#points-canvas").screenshot(path=artifacts_dir / "arm-drawing-near-base.jpg")


# --- item: past the reach ----------------------------------------------------------------------


def test_a_position_past_the_reach_is_held_with_a_note_and_comes_back_when_in_reach(
    arm_site: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    page = trial_page(arm_site, visitors, LAPTOP)
    note = page.locator("#px-1-reach")
    set_input(page, "py-1", 0.9)
    set_input(page, "px-1", 1.8)
    held = float(page.input_value("#px-1"))
    assert held < 1.8 and math.hypot(held, 0.9) <= REACH
    expect(note).to_be_visible()
    expect(note).to_contain_text("1.80 m is out of reach")
    expect(note).to_contain_text(f"held at {held:.2f} m")
    page.locator("#via-points [data-index='1']").screenshot(
        path=artifacts_dir / "arm-held-on-reach.jpg"
    )
    # The other coordinate moves back: the position asked for returns, and the note goes.
    set_input(page, "py-1", 0.5)
    assert float(page.input_value("#px-1")) == 1.8
    expect(note).to_have_text("")
    # The other one pushed out of reach now: it is the one held, and the one that says so.
    other_note = page.locator("#py-1-reach")
    set_input(page, "py-1", 1.2)
    assert float(page.input_value("#px-1")) == 1.8
    assert math.hypot(1.8, float(page.input_value("#py-1"))) <= REACH
    expect(other_note).to_contain_text("1.20 m is out of reach")
    expect(note).to_have_text("")
    set_input(page, "py-1", 0.3)
    assert (float(page.input_value("#px-1")), float(page.input_value("#py-1"))) == (1.8, 0.3)
    expect(other_note).to_have_text("")


# --- item: a phone ------------------------------------------------------------------------------


def test_on_a_phone_the_drawing_stays_in_view_while_a_points_sliders_are_edited(
    arm_site: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    page = trial_page(arm_site, visitors, PHONE)
    canvas = page.locator("#points-canvas")
    for index in (1, 3, POINTS):
        for name in ("px", "py", "pxd", "pyd"):
            slider = page.locator(f"#{name}-{index}")
            slider.focus()
            page.keyboard.press("ArrowRight")
            box, seen = canvas.bounding_box(), slider.bounding_box()
            assert box is not None and seen is not None
            # The whole drawing and the slider are on the screen, the slider not under it.
            assert box["y"] >= 0 and box["y"] + box["height"] <= PHONE["height"], (name, box)
            assert box["y"] + box["height"] <= seen["y"], (name, index, box, seen)
            assert seen["y"] + seen["height"] <= PHONE["height"], (name, index, seen)
            middle = (seen["x"] + seen["width"] / 2, seen["y"] + seen["height"] / 2)
            hit = page.evaluate(
                "([x, y]) => document.elementFromPoint(x, y)?.id ?? null", list(middle)
            )
            assert hit == f"{name}-{index}"
        page.screenshot(path=artifacts_dir / f"arm-phone-point-{index}.jpg")
