"""``teachlab pilot`` on the paper's study with its questionnaire blocks turned on."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.bots.answers import random_answers
from app.bots.pilot import run_pilot
from app.bots.teachers import teacher_factory
from app.config import get_settings
from app.design import load_design
from app.models import Participant, QuestionnaireResponse
from app.services.questionnaires import checked_answers

PAPER_FILE = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"
BOTS = 4


@pytest.fixture
def study_with_questionnaires(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """studies/paper.toml with the background block and NASA-TLX (after phase 3) on."""
    text = PAPER_FILE.read_text(encoding="utf-8").replace("enabled = false\n", "")
    path = tmp_path / "with-questionnaires.toml"
    path.write_text(text, encoding="utf-8")
    for name in ("TEACHLAB_ADMIN_TOKEN", "TEACHLAB_DATABASE_URL"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("TEACHLAB_STUDY_FILE", str(path))
    get_settings.cache_clear()
    yield path
    get_settings.cache_clear()


def test_random_answers_are_valid_for_every_shipped_item(study_with_questionnaires: Path) -> None:
    design = load_design(study_with_questionnaires)
    assert [q.name for q in design.questionnaires] == ["background", "nasa_tlx"]
    rng = np.random.default_rng(1)
    for questionnaire in design.questionnaires:
        items = [item.model_dump() for item in questionnaire.items]
        for _ in range(50):
            answers = random_answers(items, rng)
            assert checked_answers(questionnaire, answers).keys() <= answers.keys()


@pytest.mark.slow
def test_the_pilot_answers_the_questionnaires_and_completes(
    study_with_questionnaires: Path, tmp_path: Path
) -> None:
    data = run_pilot(teacher_factory("random"), BOTS, 2, work_dir=tmp_path, concurrency=2)
    assert len(data.records) == BOTS * 6  # every phase of every bot, past the questionnaires
    engine = create_engine(f"sqlite:///{tmp_path / 'pilot.db'}")
    try:
        with Session(engine) as session:
            participants = list(session.scalars(select(Participant)))
            responses = list(session.scalars(select(QuestionnaireResponse)))
    finally:
        engine.dispose()
    assert len(participants) == BOTS and all(p.completed_at for p in participants)
    assert sorted(r.questionnaire for r in responses) == ["background"] * BOTS + ["nasa_tlx"] * BOTS
    tlx = next(r for r in responses if r.questionnaire == "nasa_tlx").answers
    assert set(tlx) == {
        "mental_demand",
        "physical_demand",
        "temporal_demand",
        "performance",
        "effort",
        "frustration",
    }
    assert all(value % 5 == 0 and 0 <= value <= 100 for value in tlx.values())
