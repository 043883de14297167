"""A German browser takes part in a study that offers English and German (issue 14).

The study lets the browser choose (``languages = ["en", "de"]``); Chromium asks for German
(``de-DE``). What the scripts write (slider read-outs and what screen readers hear, the
clock, the confirmation, the status banner) is checked to be German with German numbers,
and the page view is recorded with the language the participant saw.
"""

from __future__ import annotations

import json
import re
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, Route, expect
from security.serving import ServerRun, serving_study

pytestmark = pytest.mark.browser

# What the scripts would show in English (app.script_messages): none may appear.
ENGLISH_FROM_SCRIPTS = ("Via point", "clockwise", "degrees", "failed", "could not be reached")


@pytest.fixture(scope="module")
def bilingual_study(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ServerRun, Path]]:
    """The server, and its database (serving_study keeps it in the folder)."""
    folder = tmp_path_factory.mktemp("bilingual-study")
    study_file = folder / "study.toml"
    study_file.write_text('language = "en"\nlanguages = ["en", "de"]\n')
    with serving_study(folder, TEACHLAB_STUDY_FILE=str(study_file)) as run:
        yield run, folder / "study.db"


@pytest.fixture
def german_page(browser: Browser) -> Iterator[Page]:
    context = browser.new_context(locale="de-DE")
    script_errors: list[str] = []
    page = context.new_page()
    page.on("pageerror", lambda error: script_errors.append(str(error)))
    yield page
    context.close()
    assert not script_errors, f"uncaught script errors: {script_errors}"


def lose_the_answer(route: Route) -> None:
    route.fetch()
    route.abort("connectionreset")


def page_views(database: Path) -> list[dict[str, str]]:
    with sqlite3.connect(f"file:{database}?mode=ro", uri=True) as connection:
        rows = connection.execute("SELECT payload FROM event WHERE kind = 'page_view'").fetchall()
    return [json.loads(payload) for (payload,) in rows]


def test_the_trial_page_speaks_german_from_its_scripts(
    bilingual_study: tuple[ServerRun, Path], german_page: Page
) -> None:
    server, database = bilingual_study
    page = german_page
    page.goto(server.base_url + "/?PROLIFIC_PID=browser-de")
    expect(page.locator("html")).to_have_attribute("lang", "de")
    page.get_by_role("button", name="Studie beginnen").click()
    expect(page.locator("#consent-error")).to_contain_text("Bitte setzen Sie das Häkchen")
    page.get_by_label("Ich habe die obigen Informationen gelesen").check()
    page.get_by_role("button", name="Studie beginnen").click()
    page.wait_for_url(server.base_url + "/instructions")

    page.goto(server.base_url + "/study")
    expect(page.locator("#phase-label")).to_have_text("Phase 1 von 6")
    expect(page.get_by_role("button", name="Bewegung erneut abspielen")).to_be_enabled()
    expect(page.locator("#target-clock")).to_have_text(re.compile(r"^t = \d+,\d\d s$"))

    page.focus("#q-1")
    for _ in range(5):
        page.keyboard.press("ArrowRight")
    page.focus("#qd-1")
    for _ in range(13):
        page.keyboard.press("ArrowLeft")
    expect(page.locator("#q-1-readout")).to_have_text("5°")
    expect(page.locator("#qd-1-readout")).to_have_text("-1,3 rad/s")
    expect(page.locator("#q-1")).to_have_attribute("aria-valuetext", "5 Grad")
    expect(page.locator("#qd-1")).to_have_attribute(
        "aria-valuetext", "-1,3 Radiant pro Sekunde im Uhrzeigersinn"
    )
    assert page.input_value("#qd-1") == "-1.3"  # the slider itself keeps the API's notation

    page.get_by_role("button", name="Meine Wegpunkte absenden").click()
    dialog = page.locator("#confirm-dialog")
    expect(dialog.locator("li").first).to_have_text("Wegpunkt 1: 5°, -1,3 rad/s im Uhrzeigersinn")
    expect(dialog.locator("li").nth(1)).to_have_text("Wegpunkt 2: 0°, 0,0 rad/s in Ruhe")
    page.route("**/api/participants/me/demonstrations", lose_the_answer, times=1)
    dialog.get_by_role("button", name="Absenden").click()
    banner = page.locator("#status")
    expect(banner).to_contain_text(
        "Absenden fehlgeschlagen: Der Server ist nicht erreichbar. "
        "Bitte prüfen Sie Ihre Internetverbindung."
    )
    text = page.inner_text("body")
    for english in ENGLISH_FROM_SCRIPTS:
        assert english not in text
    banner.get_by_role("button", name="Erneut versuchen").click()
    expect(page.locator("#phase-label")).to_have_text("Phase 2 von 6")

    views = page_views(database)
    assert {view["page"] for view in views} >= {"instructions", "study"}
    assert {view["language"] for view in views} == {"de"}
