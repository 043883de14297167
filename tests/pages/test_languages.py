"""Which language a participant's pages are in: the study file's, or their browser's choice.

Issue 14: the study file sets ``language`` (default English) and may let the browser choose
(``languages``, from its Accept-Language); an unknown language is refused at load with its
key and line. The paper's study stays English for everyone.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, app_on

from app.config import Settings
from app.design import DesignError, default_design, parse_design
from app.i18n import compile_catalog, negotiate_language

GERMAN_HEADING = "Bringen Sie einem Roboter eine Bewegung bei"
ENGLISH_HEADING = "Teach a robot a movement"


def consent_page(client: TestClient, accept_language: str | None) -> tuple[str, str, str | None]:
    """The consent page's heading language, its Content-Language and its Vary header."""
    headers = {"Accept-Language": accept_language} if accept_language else {}
    response = client.get("/", headers=headers)
    assert response.status_code == 200
    if GERMAN_HEADING in response.text:
        shown = "de"
    else:
        assert ENGLISH_HEADING in response.text
        shown = "en"
    return shown, response.headers["content-language"], response.headers.get("vary")


def client_for(study: str, settings: Settings, engine: Engine, tmp_path: Path) -> TestClient:
    study_file = tmp_path / "study.toml"
    study_file.write_text(study)
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    return TestClient(application, base_url=BASE_URL)


def test_the_paper_study_is_in_english_whatever_the_browser_asks(client: TestClient) -> None:
    assert default_design().language == "en"
    assert default_design().languages == ()
    for accept in (None, "de-DE,de;q=0.9", "fr"):
        assert consent_page(client, accept) == ("en", "en", None)


def test_a_study_in_german_is_german_for_every_browser(
    settings: Settings, engine: Engine, db: sessionmaker[Session], tmp_path: Path
) -> None:
    with client_for('language = "de"\n', settings, engine, tmp_path) as client:
        for accept in (None, "en-GB,en;q=0.9"):
            assert consent_page(client, accept) == ("de", "de", None)


def test_a_study_may_let_the_browser_choose_among_its_languages(
    settings: Settings, engine: Engine, tmp_path: Path
) -> None:
    study = 'language = "en"\nlanguages = ["en", "de"]\n'
    with client_for(study, settings, engine, tmp_path) as client:
        assert consent_page(client, "de-AT,de;q=0.9,en;q=0.8") == ("de", "de", "Accept-Language")
        assert consent_page(client, "fr-FR,fr;q=0.9,en;q=0.5") == ("en", "en", "Accept-Language")
        # Neither language asked for, or no header: the study's language.
        assert consent_page(client, "fr") == ("en", "en", "Accept-Language")
        assert consent_page(client, None) == ("en", "en", "Accept-Language")


@pytest.mark.parametrize(
    ("accept_language", "chosen"),
    [
        ("de", "de"),
        ("DE-ch", "de"),
        ("en;q=0.5, de", "de"),
        ("de;q=0.3, en;q=0.7", "en"),
        ("de;q=0, en;q=0.1", "en"),
        ("de;q=0", "en"),
        ("*", "en"),
        ("fr, de;q=0.2", "de"),
        ("de;q=nonsense, en", "en"),
        ("", "en"),
    ],
)
def test_the_browsers_most_wanted_offered_language_is_chosen(
    accept_language: str, chosen: str
) -> None:
    assert negotiate_language(accept_language, ("en", "de"), "en") == chosen


def test_a_regional_catalog_is_found_by_its_exact_tag_first() -> None:
    offered = ("pt", "pt_BR")
    assert negotiate_language("pt-BR", offered, "pt") == "pt_BR"
    assert negotiate_language("pt-PT", offered, "pt_BR") == "pt"


@pytest.mark.parametrize(
    ("study", "message"),
    [
        (
            'sigma = 0.1\nlanguage = "fr"\n',
            "line 2: language: no catalog for language 'fr'; available: ['en', 'de']",
        ),
        (
            'languages = ["en", "klingon"]\n',
            "line 1: languages: no catalog for language 'klingon'",
        ),
        (
            'language = "de"\n\nlanguages = ["en"]\n',
            "line 3: languages: languages ['en'] must include language 'de'",
        ),
        ('languages = ["de", "de"]\n', "line 1: languages: languages must be distinct"),
    ],
)
def test_an_unknown_language_is_refused_with_its_key_and_line(study: str, message: str) -> None:
    with pytest.raises(DesignError) as refused:
        parse_design(study)
    assert message in str(refused.value)


def test_the_languages_of_a_study_file_are_read() -> None:
    design = parse_design('language = "de"\nlanguages = ["de", "en"]\n')
    assert (design.language, design.languages) == ("de", ("de", "en"))


def a_catalog(folder: Path, msgid: str, msgstr: str) -> Path:
    path = folder / "messages.po"
    path.write_text(
        'msgid ""\nmsgstr ""\n"Content-Type: text/plain; charset=utf-8\\n"\n\n'
        f"#, python-format\nmsgid {json.dumps(msgid)}\nmsgstr {json.dumps(msgstr)}\n",
        encoding="utf-8",
    )
    return path


def test_a_catalog_compiles_in_memory(tmp_path: Path) -> None:
    path = a_catalog(tmp_path, "%(velocity)s clockwise", "%(velocity)s im Uhrzeigersinn")
    german = compile_catalog(path, "de")
    assert german.gettext("%(velocity)s clockwise") == "%(velocity)s im Uhrzeigersinn"


@pytest.mark.parametrize(
    ("msgstr", "complaint"),
    [
        ("%(velocty)s im Uhrzeigersinn", "velocty"),
        ("%(velocity)d im Uhrzeigersinn", "incompatible format"),
    ],
)
def test_a_translation_that_breaks_its_placeholders_is_refused(
    tmp_path: Path, msgstr: str, complaint: str
) -> None:
    path = a_catalog(tmp_path, "%(velocity)s clockwise", msgstr)
    with pytest.raises(ValueError, match=complaint) as refused:
        compile_catalog(path, "de")
    assert "'%(velocity)s clockwise'" in str(refused.value)


def test_a_catalog_babel_cannot_read_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "messages.po"
    path.write_text('msgid "Angle"\n', encoding="utf-8")  # its msgstr is missing
    with pytest.raises(ValueError, match="not a readable message catalog"):
        compile_catalog(path, "de")
