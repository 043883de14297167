"""The replay in the browser: after a trial with the replay feedback the participant watches
what the robot learned over the movement to teach, a reload shows it again, the page passes
axe's WCAG rules, and Continue (by keyboard) records the time spent and leads to the next
trial. One page walk (tests/replay_study.toml, the target group); a screenshot is saved.
"""

from __future__ import annotations

import math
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
    # The study file chose no measure for its replay: none is shown.
    expect(page.locator("#replay-measure")).to_have_count(0)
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


# --- a learnt movement that spins, and the measure the study file chose ----------------------

# tests/replay_spin_study.toml: sigma = 0, and two via points hanging at rest teach nothing,
# so the learnt pendulum keeps the skill's start of 40 rad/s (P1 shows E_RMSE, P2 a summary).
SPIN_STUDY = Path(__file__).resolve().parents[1] / "replay_spin_study.toml"
AT_REST = [{"q": 0.0, "qd": 0.0}, {"q": 0.0, "qd": 0.0}]
# Every straight piece of every path stroked on the replay's canvas, frame by frame: its
# style and its longest straight segment (a lineTo, or the line an arc draws to its start),
# in CSS pixels. Reset by each frame's clearRect, so it holds the last frame drawn.
RECORD_STROKES = """
(() => {
  const proto = CanvasRenderingContext2D.prototype;
  const paths = new WeakMap();
  window.replayStrokes = [];
  const mine = (ctx) => ctx.canvas.id === "replay-canvas";
  const before = (name, record) => {
    const original = proto[name];
    proto[name] = function (...args) {
      if (mine(this)) record(this, ...args);
      return original.apply(this, args);
    };
  };
  const reach = (ctx, x, y) => {
    const path = paths.get(ctx);
    if (path === undefined) return;
    if (path.at !== null) {
      path.longest = Math.max(path.longest, Math.hypot(x - path.at.x, y - path.at.y));
    }
    path.at = { x, y };
  };
  before("clearRect", () => { window.replayStrokes = []; });
  before("beginPath", (ctx) => paths.set(ctx, { at: null, longest: 0 }));
  before("moveTo", (ctx, x, y) => { const path = paths.get(ctx); if (path) path.at = { x, y }; });
  before("lineTo", reach);
  before("arc", (ctx, x, y, radius, from, to) => {
    reach(ctx, x + radius * Math.cos(from), y + radius * Math.sin(from));
    const path = paths.get(ctx);
    if (path) path.at = { x: x + radius * Math.cos(to), y: y + radius * Math.sin(to) };
  });
  before("stroke", (ctx) => {
    const path = paths.get(ctx);
    window.replayStrokes.push({ style: String(ctx.strokeStyle), longest: path ? path.longest : 0 });
  });
})();
"""
LEARNT_TRAIL = "rgba(201, 66, 14"  # replay.js's learnt colour #c9420e at its trail's alpha


@pytest.fixture(scope="module")
def spin_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    with serving_study_in_thread(SPIN_STUDY, tmp_path_factory.mktemp("spin-site")) as live:
        yield live


def _submit_at_rest(server: LiveServer, token: str, phase: int) -> None:
    with httpx.Client(base_url=server.base_url, timeout=30.0) as api:
        headers = {"Authorization": f"Bearer {token}"}
        body = {"phase": phase, "trial": 1, "points": AT_REST}
        submitted = api.post("/api/participants/me/demonstrations", json=body, headers=headers)
        assert submitted.status_code == 201, submitted.text


def _learnt(server: LiveServer, token: str, phase: int) -> dict:
    answer = httpx.get(
        server.url(f"/api/participants/me/trials/{phase}/1/learnt?fps=60"),
        headers={"Authorization": f"Bearer {token}"},
        timeout=30.0,
    )
    assert answer.status_code == 200, answer.text
    body: dict = answer.json()
    return body


def _replay_of(
    server: LiveServer, visitors: Callable[..., Page], token: str, viewport: dict
) -> Page:
    page = visitors(viewport)
    page.add_init_script(RECORD_STROKES)
    page.context.add_cookies([{"name": PARTICIPANT_COOKIE, "value": token, "url": server.base_url}])
    page.goto(server.url("/replay"))
    expect(page.get_by_role("button", name="Replay", exact=True)).to_be_enabled()
    return page


def test_a_spinning_replay_draws_its_trail_on_the_circle_and_says_that_it_spins(
    spin_server: LiveServer, visitors: Callable[..., Page], artifacts_dir: Path
) -> None:
    token = httpx.post(spin_server.url("/api/participants"), json={"consent": True}).json()["token"]
    _submit_at_rest(spin_server, token, 1)
    learnt = _learnt(spin_server, token, 1)["learnt"]
    duration = learnt["times"][-1]
    page = _replay_of(spin_server, visitors, token, {"width": 1366, "height": 900})
    # Played to its end: the last frame holds the whole trail.
    expect(page.locator("#replay-clock")).to_have_text(f"t = {duration:.2f} s", timeout=30_000)
    strokes = page.evaluate("window.replayStrokes")
    trail = [stroke for stroke in strokes if stroke["style"].startswith(LEARNT_TRAIL)]
    assert trail, strokes
    box = page.locator("#replay-canvas").bounding_box()
    assert box is not None
    # A frame turns the bob by 40 / 60 rad: a chord of it is a fifth of the canvas's height.
    longest = max(stroke["longest"] for stroke in trail)
    assert longest < 0.02 * min(box["width"], box["height"]), longest

    turns = math.floor((max(learnt["q"]) - min(learnt["q"])) / (2 * math.pi))
    assert turns >= 10
    expect(page.locator("#replay-summary")).to_have_text(
        "The learned movement goes outside the range of the movement to teach: the pendulum "
        f"swings over the top and keeps going round (full turns: {turns})."
    )
    page.screenshot(path=artifacts_dir / "replay-spinning.jpg", full_page=True)
    phone = _replay_of(spin_server, visitors, token, {"width": 390, "height": 844})
    expect(phone.locator("#replay-summary")).to_contain_text("keeps going round")
    phone.screenshot(path=artifacts_dir / "replay-spinning-phone.jpg", full_page=True)


def test_the_replay_shows_the_measure_the_study_file_chose(
    spin_server: LiveServer, visitors: Callable[..., Page]
) -> None:
    token = httpx.post(spin_server.url("/api/participants"), json={"consent": True}).json()["token"]
    _submit_at_rest(spin_server, token, 1)
    page = _replay_of(spin_server, visitors, token, {"width": 1366, "height": 900})
    ((e_rmse,),) = spin_server.query(
        "SELECT e_rmse FROM submission WHERE phase = 1 ORDER BY id DESC LIMIT 1"
    )
    shown = f"{e_rmse:.1f}" if e_rmse >= 10 else f"{e_rmse:.3f}"
    expect(page.locator("#replay-measure")).to_have_text(
        "Error of the learned movement (E_RMSE, its mean distance from the movement to teach; "
        f"0 would be perfect): {shown}"
    )

    page.get_by_role("button", name="Continue").click()
    page.wait_for_url(spin_server.url("/study"))
    _submit_at_rest(spin_server, token, 2)
    page.goto(spin_server.url("/replay"))
    # P2 sums it up in words: E_RMSE against that of a robot that stays at the start.
    target = _learnt(spin_server, token, 2)["target"]
    start = (target["q"][0], target["qd"][0])
    staying = sum(
        math.hypot(q - start[0], qd - start[1])
        for q, qd in zip(target["q"][1:], target["qd"][1:], strict=True)
    ) / (len(target["q"]) - 1)
    ((e_rmse,),) = spin_server.query(
        "SELECT e_rmse FROM submission WHERE phase = 2 ORDER BY id DESC LIMIT 1"
    )
    ratio = e_rmse / staying
    assert not 0.25 < ratio < 0.4 and not 0.9 < ratio < 1.1  # far from a verdict's edge
    expected = (
        "stays close to the movement to teach"
        if ratio <= 1 / 3
        else "follows the movement to teach only in part"
        if ratio < 1
        else "is no closer to the movement to teach than a robot that stayed where it started"
    )
    expect(page.locator("#replay-measure")).to_have_text(
        f"In short: the learned movement {expected}."
    )
