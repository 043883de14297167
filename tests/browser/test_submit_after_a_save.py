"""A submission confirmed while the sliders' save is still on its way goes after it.

The page saves the sliders a short pause after a move. A participant who moves a slider
and submits within moments has that save in flight when they confirm; sent at once, the
submission could reach the server first, and the save would then be refused with a 409
(its trial is done) and show as a failed request. The page sends the submission once the
save is answered. Here the save is held back until the participant has confirmed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from urllib.parse import urlsplit

import pytest
from live_site import LiveServer
from playwright.sync_api import Page, Request, Route, expect

pytestmark = pytest.mark.browser

DRAFT = "/api/participants/me/draft"
DEMONSTRATIONS = "/api/participants/me/demonstrations"
# Long enough for a page that does not wait to send its submission meanwhile.
HELD_MS = 1500


def test_the_submission_waits_for_the_save_under_way(
    live_server: LiveServer, visitors: Callable[..., Page]
) -> None:
    page = visitors()
    page.goto(live_server.url("/?PROLIFIC_PID=submit-after-save"))
    page.get_by_label("I have read the information above").check()
    page.get_by_role("button", name="Start the study").click()
    page.wait_for_url(live_server.url("/instructions"))
    page.goto(live_server.url("/study"))
    expect(page.locator("#q-1")).to_be_visible()

    sent: list[str] = []
    page.on("request", lambda request: sent.append(_what(request)))
    page.on("requestfinished", lambda request: sent.append(f"answered {_what(request)}"))
    held: list[Route] = []
    page.route(f"**{DRAFT}", held.append)

    page.focus("#q-1")
    page.keyboard.press("ArrowUp")
    moved = page.input_value("#q-1")
    page.wait_for_timeout(HELD_MS)  # the page's pause before a save (DRAFT_DELAY_MS) is over
    assert len(held) == 1  # the save is on its way, unanswered
    page.get_by_role("button", name="Submit my via points").click()
    page.locator("#confirm-dialog").get_by_role("button", name="Submit").click()
    page.wait_for_timeout(HELD_MS)
    assert f"POST {DEMONSTRATIONS}" not in sent
    held[0].continue_()

    expect(page.locator("#phase-label")).to_have_text("Phase 2 of 6")
    assert sent.index(f"answered PUT {DRAFT}") < sent.index(f"POST {DEMONSTRATIONS}")
    (row,) = live_server.query(
        "SELECT s.points FROM submission s JOIN participant p ON p.id = s.participant_id "
        "WHERE p.external_id = ? AND s.phase = 1",
        "submit-after-save",
    )
    # The moved slider's value was submitted (the pages' conversion, as stored exactly).
    assert json.loads(row["points"])[0][0] == float(moved) / 180 * math.pi


def _what(request: Request) -> str:
    """``METHOD /path`` of a request."""
    return f"{request.method} {urlsplit(request.url).path}"
