"""The participant's page and the dashboard while the database fails, and after.

A server of its own with a short busy timeout; the test locks its SQLite file from this
process (another process than the server's), so every write answers 503. The page must
say calmly that it is retrying, keep the sliders as they are, and submit by itself once
the lock is gone; the dashboard shows a banner meanwhile. The 503s are the point of this
test: its pages' failed requests are expected, each named by a marker.
"""

from __future__ import annotations

import json
import secrets
import sqlite3
from collections.abc import Callable, Iterator
from math import radians
from pathlib import Path

import httpx
import pytest
from numpy.testing import assert_allclose
from playwright.sync_api import Page, expect

from app.bots.live_server import LiveServer

pytestmark = pytest.mark.browser

BUSY_TIMEOUT_SECONDS = "0.3"
# The page retries after Retry-After (3 s) with backoff; its notice and its recovery are
# waited for up to this [ms].
RECOVERY_MS = 20_000
ORDINARY = [{"q": 1.2, "qd": -0.5}, {"q": -0.3, "qd": 2.5}]


@pytest.fixture
def failing_server(tmp_path: Path) -> Iterator[LiveServer]:
    server = LiveServer(
        f"sqlite:///{tmp_path / 'study.db'}",
        tmp_path,
        env={
            "TEACHLAB_ADMIN_TOKEN": secrets.token_urlsafe(32),
            "TEACHLAB_SQLITE_BUSY_TIMEOUT_SECONDS": BUSY_TIMEOUT_SECONDS,
        },
    )
    with server:
        yield server


def _participant_on_phase_one(server: LiveServer) -> str:
    """A participant past the instructions (their phase 1 sliders saved); their token."""
    with httpx.Client(base_url=server.base_url) as client:
        enrolled = client.post("/api/participants", json={"consent": True, "external_id": None})
        token = enrolled.json()["token"]
        saved = client.put(
            "/api/participants/me/draft",
            json={"phase": 1, "points": ORDINARY},
            headers={"Authorization": f"Bearer {token}"},
        )
        assert saved.status_code == 204, saved.text
    return token


def _sliders(page: Page) -> list[str]:
    return [page.input_value(f"#{name}") for name in ("q-1", "qd-1", "q-2", "qd-2")]


# The database's 503s are what this test is about: the writes of the page while the file
# is locked, and the dashboard's health poll.
@pytest.mark.expected_failure("PUT", "/api/participants/me/draft", 503)
@pytest.mark.expected_failure("POST", "/api/participants/me/events", 503)
@pytest.mark.expected_failure("POST", "/api/participants/me/demonstrations", 503)
@pytest.mark.expected_failure("GET", "/healthz", 503)
def test_the_page_retries_keeps_the_sliders_and_submits_when_the_database_is_back(
    failing_server: LiveServer, visitors: Callable[..., Page]
) -> None:
    server = failing_server
    token = _participant_on_phase_one(server)
    page = visitors()
    page.context.add_cookies(
        [{"name": "teachlab_participant", "value": token, "url": server.base_url}]
    )
    page.goto(f"{server.base_url}/study")
    expect(page.locator("#phase-label")).to_have_text("Phase 1 of 6")
    dashboard = visitors()
    dashboard.goto(f"{server.base_url}/admin/login?token={server.env['TEACHLAB_ADMIN_TOKEN']}")
    dashboard.wait_for_url(f"{server.base_url}/admin")
    banner = dashboard.locator("#database-banner")
    expect(banner).to_be_hidden()
    # Its first poll (progress and results) is done before the database is locked.
    expect(dashboard.locator("#live-status")).to_contain_text("updated")

    database = server.env["TEACHLAB_DATABASE_URL"].removeprefix("sqlite:///")
    lock = sqlite3.connect(database, isolation_level=None)
    try:
        lock.execute("BEGIN IMMEDIATE")
        page.focus("#q-1")
        for _ in range(3):
            page.keyboard.press("ArrowUp")
        moved = _sliders(page)
        notice = page.locator("#retrying")
        expect(notice).to_be_visible(timeout=RECOVERY_MS)
        expect(notice).to_have_attribute("role", "status")
        expect(notice).to_contain_text("briefly unavailable")
        expect(page.locator("#status")).to_be_hidden()  # no alarm, no button to press

        page.get_by_role("button", name="Submit my via points").click()
        page.locator("#confirm-dialog").get_by_role("button", name="Submit").click()
        expect(page.get_by_role("button", name="Submitting…")).to_be_visible()
        expect(banner).to_be_visible(timeout=RECOVERY_MS)
        expect(banner).to_contain_text("The database is failing")
        page.wait_for_timeout(1000)  # a retry or two later, still waiting, still as set
        expect(notice).to_be_visible()
        assert _sliders(page) == moved
    finally:
        lock.execute("ROLLBACK")
        lock.close()

    expect(page.locator("#phase-label")).to_have_text("Phase 2 of 6", timeout=RECOVERY_MS)
    expect(page.locator("#retrying")).to_be_hidden()
    expect(banner).to_be_hidden(timeout=RECOVERY_MS)
    with sqlite3.connect(f"file:{database}?mode=ro", uri=True) as connection:
        rows = connection.execute("SELECT phase, points FROM submission").fetchall()
    assert len(rows) == 1 and rows[0][0] == 1
    # What the sliders showed while the database was failing is what was stored.
    q_1, qd_1, q_2, qd_2 = (float(value) for value in moved)
    stored = json.loads(rows[0][1])
    # The page converts degrees with its own rounding, to the last bit.
    assert_allclose(stored, [[radians(q_1), qd_1], [radians(q_2), qd_2]], rtol=1e-12)
