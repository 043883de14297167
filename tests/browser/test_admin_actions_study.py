"""The experimenter's dashboard of studies/followup.toml, a study of actions, in a real browser.

Simulated teachers (the pilot's bots, over HTTP) take part first, so the dashboard has a
training block of eight trials to show. Its results must show data or a true sentence
(|det Phibar| is not a measure of actions at the study's own states: the page says so rather
than "No submissions yet"), no two texts of a chart may overlap, and the footnote under the
protocol must describe this study's design. On a phone no table may widen the page: each
scrolls in its own box. Screenshots go to test-artifacts/admin-actions/.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from live_site import LiveServer, serving_study_in_thread
from playwright.sync_api import Page, ViewportSize, expect

from app.bots.pilot import run_pilot
from app.bots.teachers import teacher_factory

pytestmark = pytest.mark.browser

FOLLOWUP = Path(__file__).resolve().parents[2] / "studies" / "followup.toml"
BOTS = 4  # one permuted block: two of each group
TRIALS = 12  # the follow-up's trials per participant
LAPTOP: ViewportSize = {"width": 1366, "height": 900}
PHONE: ViewportSize = {"width": 390, "height": 844}
# A busy machine: allow for slow answers rather than fail on a busy moment.
LIVE_UPDATE_MS = 30_000

# Pairs of a chart's texts whose boxes (in CSS px, as drawn) intersect.
OVERLAPPING_TEXTS = """(svg) => {
  const texts = [...svg.querySelectorAll("text")];
  const boxes = texts.map((t) => [t.textContent, t.getBoundingClientRect()]);
  const pairs = [];
  boxes.forEach(([a, p], i) => boxes.slice(i + 1).forEach(([b, q]) => {
    const apart = p.right <= q.left + 0.5 || q.right <= p.left + 0.5
      || p.bottom <= q.top + 0.5 || q.bottom <= p.top + 0.5;
    if (!apart) pairs.push(`${a} / ${b}`);
  }));
  return pairs;
}"""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving_study_in_thread(FOLLOWUP, tmp_path_factory.mktemp("followup-admin")) as live:
        # In a thread of its own: the pilot runs its own event loop (asyncio.run).
        with ThreadPoolExecutor(1) as pool:
            pilot = pool.submit(
                run_pilot,
                teacher_factory("learner"),
                BOTS,
                seed=3,
                url=live.base_url,
                admin_token=live.admin_token,
            ).result()
        assert len(pilot.records) == BOTS * TRIALS
        yield live


def _dashboard(visitors: Callable[..., Page], server: LiveServer, viewport: ViewportSize) -> Page:
    page = visitors(viewport)
    page.goto(server.url(f"/admin/login?token={server.admin_token}"))
    expect(page).to_have_url(server.url("/admin"), timeout=LIVE_UPDATE_MS)
    expect(page.locator("#chart-e_rmse .mark").first).to_be_visible(timeout=LIVE_UPDATE_MS)
    return page


def test_no_chart_of_an_actions_study_claims_there_is_nothing_to_show(
    visitors: Callable[..., Page], server: LiveServer, artifacts_dir: Path
) -> None:
    page = _dashboard(visitors, server, LAPTOP)
    results = page.locator("section", has=page.get_by_role("heading", name="Results so far"))
    expect(results).to_contain_text(f"{BOTS * TRIALS} submissions")
    # Every trial is in: |det Φ̄| says why it is not shown rather than "No submissions yet".
    expect(results).not_to_contain_text("No submissions")
    expect(results.get_by_role("figure").first).to_contain_text(
        "not reported in this study: its participants set actions at states the study gives"
    )
    # E_RMSE has each group's mark in every trial, the training block's included.
    assert page.locator("#chart-e_rmse .mark").count() == TRIALS * 2
    shots = artifacts_dir / "admin-actions"
    shots.mkdir(exist_ok=True)
    page.screenshot(path=shots / "dashboard-laptop.jpg", full_page=True)


def test_the_twelve_trials_on_the_axis_do_not_overlap(
    visitors: Callable[..., Page], server: LiveServer
) -> None:
    page = _dashboard(visitors, server, LAPTOP)
    chart = page.locator("#chart-e_rmse")
    assert chart.evaluate(OVERLAPPING_TEXTS) == []
    # The block is still named, under its trials' numbers.
    expect(chart).to_contain_text("P3 S1")


def test_the_footnote_describes_the_studys_own_design(
    visitors: Callable[..., Page], server: LiveServer
) -> None:
    page = _dashboard(visitors, server, LAPTOP)
    # Torques at the given states, no noise (the learner gets them as set), the block.
    note = page.locator("#design-note")
    expect(note).to_contain_text("Actions set by the participant at 3 given states per trial")
    expect(note).to_contain_text("|u| ≤ 20 N m, no noise")
    expect(note).to_contain_text("1 trial per phase, 8 in P3")
    expect(note).not_to_contain_text("via points")


def _fits_the_phone(page: Page, path: str) -> None:
    page.wait_for_load_state("networkidle")
    width = page.evaluate("document.documentElement.scrollWidth")
    assert width <= PHONE["width"], f"{path} is {width} px wide on a {PHONE['width']} px phone"
    # A table wider than the screen scrolls in its own box, inside the screen.
    for box in page.locator(".table-scroll").all():
        bounds = box.bounding_box()
        assert bounds is not None and bounds["x"] + bounds["width"] <= PHONE["width"], path


def test_on_a_phone_the_experimenters_pages_are_no_wider_than_the_screen(
    visitors: Callable[..., Page], server: LiveServer, artifacts_dir: Path
) -> None:
    page = _dashboard(visitors, server, PHONE)
    _fits_the_phone(page, "/admin")
    shots = artifacts_dir / "admin-actions"
    shots.mkdir(exist_ok=True)
    page.screenshot(path=shots / "dashboard-phone.jpg", full_page=True)
    (someone,) = server.query("SELECT id FROM participant ORDER BY id LIMIT 1")
    path = f"/admin/participants/{someone['id']}"
    page.goto(server.url(path), timeout=LIVE_UPDATE_MS)
    _fits_the_phone(page, path)
