"""The study file's ``[consent]`` table: read, and refused with its key and line when wrong."""

from __future__ import annotations

import pytest

from app.consent_design import Block, blocks_of
from app.design import DesignError, default_design, parse_design

SESSIONS = """
[[sessions]]
phases = [4, 5, 6]
after_days = 7
window_days = 3
"""


def test_the_default_has_no_lines_of_the_labs() -> None:
    consent = default_design().consent
    assert consent.contact is None and consent.ethics_reference is None
    assert consent.duration_minutes is None and consent.text_in("en") is None


def test_the_table_gives_the_lines_and_the_contact_other_pages_name() -> None:
    design = parse_design(
        '[consent]\ncontact = "Dr. A, a@lab.example.org"\nduration_minutes = 30\n'
        'ethics_reference = "UREC 1"\ndata_handling = "Kept ten years."\n'
    )
    assert design.consent.contact == "Dr. A, a@lab.example.org"
    assert design.consent.duration_minutes == 30
    assert design.consent.data_handling_in("en") == "Kept ten years."


def test_a_text_by_language_gives_each_language_its_own() -> None:
    design = parse_design(
        'languages = ["en", "de"]\n[consent]\ntext = {en = "Hello.", de = "Hallo."}\n'
    )
    assert design.consent.text_in("de") == (Block("paragraph", ("Hallo.",)),)
    assert design.consent.text_in("en") == (Block("paragraph", ("Hello.",)),)


def test_durations_per_session_are_one_per_session() -> None:
    design = parse_design(SESSIONS + "[consent]\nduration_minutes = [25, 10]\n")
    assert design.consent.sessions_minutes() == (25, 10)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('contakt = "a@b"', r"line 2: consent.contakt: Extra inputs are not permitted"),
        ("duration_minutes = 0", r"line 2: consent.duration_minutes"),
        ('ethics_reference = ""', r"line 2: consent.ethics_reference"),
        (
            "duration_minutes = [20, 10, 5]",
            r"line 2: consent.duration_minutes: gives 3 durations for a study of 1 session",
        ),
        ('text = {de = "Hallo."}', r"consent.text.de: 'de' is not a language of the study"),
        ('text = {en = "Hello."}\nfoo = 1', r"line 3: consent.foo"),
    ],
)
def test_a_wrong_key_is_refused_with_its_key_and_line(table: str, message: str) -> None:
    with pytest.raises(DesignError, match=message):
        parse_design(f"[consent]\n{table}\n")


def test_a_text_by_language_must_give_every_language_of_the_study() -> None:
    with pytest.raises(DesignError, match=r"consent.text: gives no text in 'de'"):
        parse_design('languages = ["en", "de"]\n[consent]\ntext = {en = "Hello."}\n')


def test_the_text_is_paragraphs_and_lists() -> None:
    text = "First line\nof one paragraph.\n\n- an item\n  that goes on\n- another\n\n\nLast."
    assert blocks_of(text) == (
        Block("paragraph", ("First line of one paragraph.",)),
        Block("list", ("an item that goes on", "another")),
        Block("paragraph", ("Last.",)),
    )
