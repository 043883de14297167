"""The participant pages in every shipped language: nothing left in English, nothing missing.

Issue 14: the pages' text and their scripts' words come from message catalogs; English and
German are shipped; numbers are written as the page's language writes them. Two checks
find an untranslated string whichever way it slipped through:

- the catalogs are complete: what ``pybabel extract`` (the README's command) finds in the
  templates and script messages is exactly what the template ``messages.pot`` and every
  ``.po`` file hold, and every German entry is translated, not fuzzy, and keeps the
  msgid's placeholders;
- every participant page (consent, instructions, an unguided and a guided trial, done),
  rendered in German, shows no text of its English rendering and none of the English
  msgids: a string nobody marked for translation is the same in both renderings.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from html.parser import HTMLParser
from pathlib import Path

import pytest
from babel.messages.catalog import Catalog
from babel.messages.frontend import CommandLineInterface
from babel.messages.pofile import read_po
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, app_on, enrol, enrol_in_group, submit

from app.config import Settings
from app.i18n import LOCALE_DIR, available_languages, catalog_path

REPO_ROOT = Path(__file__).resolve().parents[2]
TEMPLATE_CATALOG = LOCALE_DIR / "messages.pot"
SHIPPED = ("en", "de")
EXTERNAL_ID = "PID-4711"
# Attributes whose values a participant reads or hears.
READ_ATTRIBUTES = ("aria-label", "aria-valuetext", "title", "alt", "placeholder")
# The README's extraction command (its output file is the test's own).
EXTRACT = ["extract", "-F", "babel.cfg", "-k", "N_", "-c", "TRANSLATORS:", "--no-location"]


def pybabel(*arguments: str) -> None:
    """The ``pybabel`` command, run by Babel's own command line in this process."""
    with contextlib.chdir(REPO_ROOT), contextlib.redirect_stdout(io.StringIO()):
        CommandLineInterface().run(["pybabel", "-q", *arguments])


def read_catalog(path: Path, locale: str | None = None) -> Catalog:
    with path.open("rb") as source:
        return read_po(source, locale=locale)


def msgids(catalog: Catalog) -> set[str | tuple[str, ...]]:
    return {message.id for message in catalog if message.id}


@pytest.fixture(scope="module")
def extracted(tmp_path_factory: pytest.TempPathFactory) -> Catalog:
    output = tmp_path_factory.mktemp("extracted") / "messages.pot"
    pybabel(*EXTRACT, "-o", str(output), ".")
    return read_catalog(output)


def test_the_shipped_languages_are_english_and_german() -> None:
    assert available_languages() == SHIPPED


def test_the_catalogs_hold_exactly_what_extraction_finds(extracted: Catalog) -> None:
    found = msgids(extracted)
    assert len(found) > 50  # the templates and the scripts' messages were both read
    assert msgids(read_catalog(TEMPLATE_CATALOG)) == found, (
        "app/locale/messages.pot is out of date: run the README's pybabel extract"
    )
    for language in SHIPPED[1:]:
        held = msgids(read_catalog(catalog_path(language), language))
        assert not found - held, f"{language}: missing, run pybabel update: {found - held}"
        assert not held - found, f"{language}: no longer in the pages: {held - found}"


@pytest.mark.parametrize("language", SHIPPED[1:])
def test_every_message_is_translated_with_its_placeholders(language: str) -> None:
    catalog = read_catalog(catalog_path(language), language)
    for message in catalog:
        if not message.id:
            continue
        strings = message.string if isinstance(message.string, tuple) else (message.string,)
        assert len(strings) == (catalog.num_plurals if message.pluralizable else 1), message.id
        assert all(strings), f"{language}: untranslated: {message.id!r}"
        assert not message.fuzzy, f"{language}: marked fuzzy (unsure): {message.id!r}"
    problems = [
        (message.id, [str(error) for error in errors]) for message, errors in catalog.check()
    ]
    assert problems == [], f"{language}: placeholders differ from the msgid: {problems}"


# --- the pages, rendered ------------------------------------------------------------------------


class _ReadableText(HTMLParser):
    """The text a participant reads or hears: text nodes (outside scripts and styles) and
    the attributes read aloud, each with its whitespace collapsed."""

    def __init__(self) -> None:
        super().__init__()
        self.texts: list[str] = []
        self._skipping = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in {"script", "style"}:
            self._skipping += 1
        for name, value in attrs:
            if name in READ_ATTRIBUTES and value:
                self._keep(value)

    def handle_endtag(self, tag: str) -> None:
        if tag in {"script", "style"}:
            self._skipping -= 1

    def handle_data(self, data: str) -> None:
        if not self._skipping:
            self._keep(data)

    def _keep(self, text: str) -> None:
        text = " ".join(text.split())
        if text:
            self.texts.append(text)


@dataclass(frozen=True)
class Rendering:
    language: str
    html: str
    content_language: str

    @property
    def texts(self) -> list[str]:
        parser = _ReadableText()
        parser.feed(self.html)
        return parser.texts

    @property
    def script_messages(self) -> dict[str, str]:
        match = re.search(
            r'<script type="application/json" id="messages">(.*?)</script>', self.html, re.S
        )
        assert match, "the page carries no messages for its scripts"
        return json.loads(match.group(1))

    @property
    def html_lang(self) -> str:
        match = re.search(r'<html lang="([^"]+)">', self.html)
        assert match
        return match.group(1)


PageKey = tuple[str, str]  # (page, language)


@pytest.fixture(scope="module")
def renderings(tmp_path_factory: pytest.TempPathFactory) -> dict[PageKey, Rendering]:
    """Every participant page in every shipped language, rendered for one participant of
    each group (the guided trial is the target group's P3): one study file per language."""
    folder = tmp_path_factory.mktemp("renderings")
    pages: dict[PageKey, Rendering] = {}
    for language in SHIPPED:
        study_file = folder / f"{language}.toml"
        study_file.write_text(f'language = "{language}"\n')
        pages.update(_render_every_page(folder / language, study_file, language))
    return pages


def _render_every_page(
    folder: Path, study_file: Path, language: str
) -> Iterator[tuple[PageKey, Rendering]]:
    # Imported here: these tests build their own database (module scope, not per test).
    from app.db import Base, create_db_engine

    folder.mkdir()
    database_url = f"sqlite:///{folder / 'study.db'}"
    engine: Engine = create_db_engine(database_url)
    Base.metadata.create_all(engine)
    settings = Settings(
        database_url=database_url,
        admin_token="test-admin-token-0123456789abcdef",
        study_file=study_file,
    )
    db = sessionmaker(engine, class_=Session)
    application = app_on(settings, engine)
    try:
        with TestClient(application, base_url=BASE_URL) as client:
            yield from _visit(client, db, language)
    finally:
        engine.dispose()


def _visit(
    client: TestClient, db: sessionmaker[Session], language: str
) -> Iterator[tuple[PageKey, Rendering]]:
    def page(name: str, path: str, enrolled: Enrolled | None = None) -> tuple[PageKey, Rendering]:
        response = client.get(path, headers=enrolled.headers if enrolled else {})
        assert response.status_code == 200, (path, response.text)
        rendering = Rendering(language, response.text, response.headers["content-language"])
        return (name, language), rendering

    yield page("consent", f"/?PROLIFIC_PID={EXTERNAL_ID}")
    target = enrol_in_group(client, db, "target")
    yield page("instructions", "/instructions", target)
    yield page("trial", "/study", target)
    for phase in (1, 2):
        submit(client, target, phase, ORDINARY)
    yield page("guided trial", "/study", target)
    for phase in range(3, 7):
        submit(client, target, phase, ORDINARY)
    yield page("done", "/done", target)


PAGES = ("consent", "instructions", "trial", "guided trial", "done")


def _the_same_in_german() -> set[str]:
    """The msgids the German catalog keeps as they are (a unit, a formula)."""
    catalog = read_catalog(catalog_path("de"), "de")
    return {message.id for message in catalog if message.id and message.id == message.string}


def _has_words(text: str) -> bool:
    return re.search(r"[^\W\d_]{2,}", text) is not None


def _data_shown(page: str, renderings: dict[PageKey, Rendering]) -> set[str]:
    """What a page shows as data, not words: the recruiter's id, the completion code."""
    shown = {EXTERNAL_ID}
    if page == "done":
        code = re.search(r'id="completion-code">([^<]+)<', renderings[(page, "en")].html)
        assert code
        shown.add(code.group(1))
    return shown


@pytest.mark.parametrize("page", PAGES)
def test_the_german_page_shows_no_english_text(
    page: str, renderings: dict[PageKey, Rendering]
) -> None:
    english, german = renderings[(page, "en")], renderings[(page, "de")]
    assert len(german.texts) == len(english.texts) > 5
    same = {text for text in german.texts if _has_words(text)} & set(english.texts)
    assert same - _data_shown(page, renderings) == set(), f"{page}: not translated"
    assert german.script_messages.keys() == english.script_messages.keys()
    alike = _the_same_in_german()
    for key, message in german.script_messages.items():
        assert message != english.script_messages[key] or message in alike, key


@pytest.mark.parametrize("page", PAGES)
def test_the_german_page_holds_no_english_msgid(
    page: str, renderings: dict[PageKey, Rendering], extracted: Catalog
) -> None:
    german_catalog = read_catalog(catalog_path("de"), "de")
    text = " ".join(renderings[(page, "de")].texts)
    for message in extracted:
        if not message.id:
            continue
        for msgid in message.id if isinstance(message.id, tuple) else (message.id,):
            entry = german_catalog.get(message.id)
            translated = entry.string if entry is not None else ""
            if msgid in (translated if isinstance(translated, tuple) else (translated,)):
                continue  # the same in German ("%(velocity)s rad/s")
            # The msgid's words between its placeholders and markup, as a reader sees them.
            for part in re.split(r"%\(\w+\)s|<[^>]+>", msgid):
                if len(part.split()) >= 2:
                    assert part.strip() not in text, f"{page}: English {part.strip()!r}"


@pytest.mark.parametrize("language", SHIPPED)
@pytest.mark.parametrize("page", PAGES)
def test_the_page_says_its_language(
    page: str, language: str, renderings: dict[PageKey, Rendering]
) -> None:
    rendering = renderings[(page, language)]
    assert rendering.html_lang == language
    assert rendering.content_language == language


def test_only_the_guided_german_trial_mentions_the_score(
    renderings: dict[PageKey, Rendering],
) -> None:
    for page in PAGES:
        guided = page == "guided trial"
        assert ("punktzahl" in renderings[(page, "de")].html.lower()) == guided, page


def test_numbers_are_written_as_the_language_writes_them(
    renderings: dict[PageKey, Rendering],
) -> None:
    english, german = renderings[("trial", "en")], renderings[("trial", "de")]
    assert "-5.0 clockwise" in english.texts and "5.0 anticlockwise" in english.texts
    assert "-5,0 im Uhrzeigersinn" in german.texts
    assert "5,0 gegen den Uhrzeigersinn" in german.texts
    assert "t = 0.00 s" in english.texts and "t = 0,00 s" in german.texts
    # The sliders' own values stay in the API's notation, whatever the language.
    for rendering in (english, german):
        assert re.findall(r'data-coordinate="qd"\s+min="(-5\.0)" max="(5\.0)"', rendering.html)
    instructions = renderings[("instructions", "de")].texts
    assert any("-2,0 rad/s oder weniger" in text for text in instructions)


def test_a_saved_draft_is_shown_in_the_pages_language(
    settings: Settings, engine: Engine, db: sessionmaker[Session], tmp_path: Path
) -> None:
    study_file = tmp_path / "study.toml"
    study_file.write_text('language = "de"\n')
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    with TestClient(application, base_url=BASE_URL) as client:
        enrolled = enrol(client, db)
        draft = {"phase": 1, "points": [{"q": 0.5, "qd": -1.3}, {"q": -0.5, "qd": 2.5}]}
        client.put(
            "/api/participants/me/draft", json=draft, headers=enrolled.headers
        ).raise_for_status()
        page = client.get("/study", headers=enrolled.headers).text
    assert '<output id="qd-1-readout" for="qd-1">-1,3 rad/s</output>' in page
    assert '<output id="qd-2-readout" for="qd-2">2,5 rad/s</output>' in page
    assert re.findall(r'data-coordinate="qd".*?value="([^"]+)"', page, flags=re.S) == [
        "-1.3",
        "2.5",
    ]
