"""The experimenter in a real browser: sign in, watch the dashboard live, download, analyse.

Participants are made through the participant API (httpx) while the dashboard is open;
the dashboard must show them without a reload. Screenshots of the sign-in form, the
dashboard, a participant's page and the analysis page go to test-artifacts/admin/.
"""

from __future__ import annotations

import json
import math
import re
import zipfile
from pathlib import Path

import httpx
import pytest
from live_site import LiveServer
from playwright.sync_api import Page, expect

pytestmark = pytest.mark.browser

PHASES = 6
# The machine is shared: allow for slow answers rather than fail on a busy moment.
LIVE_UPDATE_MS = 20_000


def _enrol(server: LiveServer, external_id: str) -> httpx.Client:
    """A participant's own HTTP client, carrying their token."""
    client = httpx.Client(base_url=server.base_url, timeout=30.0)
    response = client.post("/api/participants", json={"external_id": external_id, "consent": True})
    assert response.status_code == 201, response.text
    client.headers["Authorization"] = f"Bearer {response.json()['token']}"
    client.cookies.clear()
    return client


def _submit(client: httpx.Client, phase: int, points: list[tuple[float, float]]) -> None:
    body = {"phase": phase, "points": [{"q": q, "qd": qd} for q, qd in points]}
    response = client.post("/api/participants/me/demonstrations", json=body)
    assert response.status_code == 201, response.text


def _newest_group(server: LiveServer) -> str:
    # The participant never learns their group; the experimenter's API says it.
    admin = httpx.get(
        server.url("/api/admin/progress"),
        headers={"Authorization": f"Bearer {server.admin_token}"},
    ).json()
    return admin["recent"][0]["group"]


def _teach(server: LiveServer, external_id: str, phases: int, skill_shift: float) -> None:
    """A participant who submits ``phases`` phases; larger ``skill_shift``, better points."""
    client = _enrol(server, external_id)
    for phase in range(1, phases + 1):
        spread = min(math.pi / 2, 0.4 + skill_shift * phase)
        _submit(client, phase, [(spread, 1.0 + 0.5 * phase), (-spread, 4.0 - 0.3 * phase)])
    client.close()


def _number(page: Page, selector: str) -> int:
    return int(page.locator(selector).inner_text())


def _sign_in(page: Page, server: LiveServer, shots: Path) -> None:
    page.goto(server.url("/admin"))
    expect(page).to_have_url(re.compile(r"/admin/login\?next="))
    expect(page.get_by_role("heading", name="Experimenter sign-in")).to_be_visible()
    page.fill("#token", "not-the-token")
    page.click("button[type=submit]")
    expect(page.get_by_role("alert")).to_contain_text("not right")
    page.screenshot(path=shots / "login.jpg")
    page.fill("#token", server.admin_token)
    page.click("button[type=submit]")
    expect(page).to_have_url(server.url("/admin"))


@pytest.mark.expected_failure("POST", "/admin/login", 401)  # a wrong token first
def test_the_experimenter_watches_the_study_live_and_downloads_it(
    page: Page, live_server: LiveServer, artifacts_dir: Path
) -> None:
    shots = artifacts_dir / "admin"
    shots.mkdir(exist_ok=True)
    _sign_in(page, live_server, shots)
    expect(page.locator("#live-status")).to_contain_text("Live", timeout=LIVE_UPDATE_MS)
    before = _number(page, '[data-total="participants"]')
    completed_before = _number(page, '[data-total="completed"]')

    # A participant starts and submits P1 while the dashboard is open.
    newcomer = _enrol(live_server, "BROWSER-live-1")
    _submit(newcomer, 1, [(math.pi / 2, 5.0), (-math.pi / 2, 5.0)])
    expect(page.locator('[data-total="participants"]')).to_have_text(
        str(before + 1), timeout=LIVE_UPDATE_MS
    )
    group = _newest_group(live_server)
    row = page.locator("#recent-table tbody tr").first
    expect(row).to_contain_text("BROWSER-live-1", timeout=LIVE_UPDATE_MS)
    expect(row).to_contain_text(group)

    # More of the study comes in: finished participants of both groups, one mid-way.
    for i in range(8):
        _teach(live_server, f"BROWSER-done-{i}", PHASES, 0.05 + 0.04 * (i % 4))
    _teach(live_server, "BROWSER-mid", 3, 0.1)
    expect(page.locator('[data-total="completed"]')).to_have_text(
        str(completed_before + 8), timeout=LIVE_UPDATE_MS
    )
    expect(page.locator("#chart-abs_det_phibar .mark").first).to_be_visible(timeout=LIVE_UPDATE_MS)
    expect(page.locator("#chart-e_rmse .mark").first).to_be_visible(timeout=LIVE_UPDATE_MS)
    expect(page.locator("#results-note")).to_contain_text("submissions")
    page.screenshot(path=shots / "dashboard.jpg", full_page=True)

    # The study link with Prolific's placeholders is there to copy.
    prolific = page.get_by_label("Prolific")
    expect(prolific).to_have_value(re.compile(r"PROLIFIC_PID=\{\{%PROLIFIC_PID%\}\}"))

    # Download everything.
    with page.expect_download() as download_info:
        page.get_by_role("link", name="Download data (.zip)").click()
    archive = download_info.value.path()
    with zipfile.ZipFile(archive) as bundle:
        names = set(bundle.namelist())
        assert "codebook.md" in names
        submissions = json.loads(bundle.read("submissions.json"))
    assert {"participants.csv", "submissions.csv", "events.csv", "summary.csv"} <= names
    assert any(
        r["phase"] == 1 and r["abs_det_phibar"] == pytest.approx(1.0)
        for r in submissions
        if r["participant_id"]
        == live_server.query("SELECT id FROM participant WHERE external_id = ?", "BROWSER-live-1")[
            0
        ]["id"]
    )

    # A participant's page, reached from the dashboard.
    page.locator("#recent-table tbody tr", has_text="BROWSER-mid").get_by_role("link").click()
    expect(page.get_by_role("heading", name=re.compile(r"Participant #\d+"))).to_be_visible()
    expect(page.locator("table").first).to_contain_text("P3")
    page.screenshot(path=shots / "participant.jpg", full_page=True)

    # Or found by the recruiter id a participant quotes in a message.
    page.get_by_role("link", name="Dashboard").click()
    page.get_by_label("Find a participant").fill("BROWSER-done-3")
    page.get_by_role("button", name="Open").click()
    expect(page.get_by_text("BROWSER-done-3")).to_be_visible()

    # The analysis of the live data, with its interactive chart.
    page.get_by_role("link", name="Analysis").click()
    expect(page.get_by_role("heading", name="Analysis of the live data")).to_be_visible()
    bars = page.locator("#comparison-chart .mark")
    expect(bars.first).to_be_visible(timeout=LIVE_UPDATE_MS)
    assert bars.count() == 8, "four comparisons x two groups"
    bars.first.hover()
    expect(page.locator(".tooltip")).to_contain_text("mean")
    page.get_by_role("button", name=re.compile("RMSE")).click()
    expect(page.get_by_role("button", name=re.compile("RMSE"))).to_have_attribute(
        "aria-pressed", "true"
    )
    page.get_by_role("button", name=re.compile("det")).click()
    expect(page.locator("img.figure")).to_be_visible(timeout=LIVE_UPDATE_MS)
    page.screenshot(path=shots / "analysis.jpg", full_page=True)

    # Signing out closes the experimenter's side again.
    page.get_by_role("button", name="Sign out").click()
    expect(page).to_have_url(re.compile(r"/admin/login"))
    page.goto(live_server.url("/admin"))
    expect(page).to_have_url(re.compile(r"/admin/login\?next="))
    newcomer.close()


def test_the_printed_link_signs_a_browser_in(page: Page, live_server: LiveServer) -> None:
    page.goto(live_server.url(f"/admin/login?token={live_server.admin_token}"))
    expect(page).to_have_url(live_server.url("/admin"))
    assert live_server.admin_token not in page.url
    cookie = next(c for c in page.context.cookies() if c["name"] == "teachlab_admin")
    assert cookie["httpOnly"] is True
    assert cookie["sameSite"] == "Strict"
