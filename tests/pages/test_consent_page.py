"""What the consent page says the study stores and asks, for every shipped study file.

The page is the participant's informed consent, so each line must be true of the study in
use: the paper's page keeps its words except where they were not true (the data are not
stored anonymously: a recruiter id and the link's parameters are stored with them), and a
study of return visits and questionnaires says so before anyone agrees.
"""

from __future__ import annotations

import re
from html import unescape
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import Engine
from study_client import BASE_URL, app_on

from app.config import Settings

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def text_of(page: str) -> str:
    """The page's words, without markup and with single spaces."""
    return re.sub(r"\s+", " ", unescape(re.sub(r"<[^>]+>", " ", page)))


def consent_text(settings: Settings, engine: Engine, study: str | None, query: str = "") -> str:
    """The words of the consent page of ``studies/<study>.toml`` (the paper's for None)."""
    study_file = None if study is None else STUDIES / f"{study}.toml"
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    with TestClient(application, base_url=BASE_URL) as client:
        return text_of(client.get(f"/{query}").text)


def test_the_papers_consent_says_truly_what_is_stored(settings: Settings, engine: Engine) -> None:
    page = consent_text(settings, engine, None, "?PROLIFIC_PID=p-1&STUDY_ID=s-7&SESSION_ID=x")
    assert "anonymous" not in page
    assert "The data are stored without your name and used for research only." in page
    assert "Your recruitment id p-1 , to credit your participation." in page
    assert "The other parameters of the link you came from (STUDY_ID, SESSION_ID)" in page
    # The rest is the paper's page as it was.
    assert "In each of 6 phases you watch a movement and choose 2 moments of it" in page
    assert "trials" not in page and "questionnaire" not in page and "session" not in page


def test_a_study_of_return_visits_and_questionnaires_says_so_at_consent(
    settings: Settings, engine: Engine
) -> None:
    page = consent_text(settings, engine, "retention")
    assert "The study has 2 sessions on different days." in page
    assert "Session 2 opens 7 days after the previous one ends and stays open for 7 days." in page
    assert "You also answer 2 short questionnaires." in page
    assert "Your answers to the questionnaires." in page
