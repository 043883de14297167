"""``teachlab pilot`` on studies/retention.toml: two visits a week apart, the week shortened."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.analysis import analyse
from app.analysis.plan import plan_from_design
from app.bots.pilot import run_pilot
from app.bots.teachers import teacher_factory
from app.cli import main
from app.config import get_settings
from app.design import load_design
from app.models import Participant, QuestionnaireResponse, ReturnVisit, Submission
from app.session_design import with_day_seconds

RETENTION_FILE = Path(__file__).resolve().parents[2] / "studies" / "retention.toml"
BOTS = 2
# A week's break and window take 2.1 s each: room for a busy machine.
DAY_SECONDS = 0.3


@pytest.fixture(autouse=True)
def retention_study(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    for name in ("TEACHLAB_ADMIN_TOKEN", "TEACHLAB_DATABASE_URL"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("TEACHLAB_STUDY_FILE", str(RETENTION_FILE))
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


def test_the_pilot_runs_both_visits_and_compares_across_the_week(tmp_path: Path) -> None:
    design = with_day_seconds(load_design(RETENTION_FILE), DAY_SECONDS)
    data = run_pilot(
        teacher_factory("random"),
        BOTS,
        5,
        work_dir=tmp_path,
        concurrency=2,
        day_seconds=DAY_SECONDS,
    )
    assert len(data.records) == BOTS * 6
    analysis = analyse(data.records, plan_from_design(design), design.groups)
    spans = {(c.earlier, c.later) for c in analysis.comparisons}
    assert {(1, 5), (2, 6)} <= spans  # the paper's comparisons, across the two visits

    engine = create_engine(f"sqlite:///{tmp_path / 'pilot.db'}")
    try:
        with Session(engine) as session:
            assert all(p.completed_at for p in session.scalars(select(Participant)))
            visits = list(session.scalars(select(ReturnVisit)))
            assert [v.session for v in visits] == [2] * BOTS
            assert all(v.returned_at and v.late is False for v in visits)
            sessions = set(session.execute(select(Submission.phase, Submission.session)).all())
            assert sessions == {(1, 1), (2, 1), (3, 1), (4, 1), (5, 2), (6, 2)}
            names = sorted(session.scalars(select(QuestionnaireResponse.questionnaire)))
            assert names == ["background"] * BOTS + ["nasa_tlx"] * BOTS
    finally:
        engine.dispose()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--day-seconds", "0"], "more than 0 and at most 86400 seconds"),
        (["--day-seconds", "soon"], "expected a number of seconds"),
    ],
)
def test_a_bad_day_length_exits_2_with_a_message(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["pilot", *argv])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err


def test_a_shortened_day_needs_an_in_process_pilot_of_a_study_with_sessions(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    remote = ["--url", "http://127.0.0.1:9", "--admin-token", "x", "--day-seconds", "1"]
    assert main(["pilot", *remote]) == 1
    assert "a server's delays are its own study file's" in capsys.readouterr().err
    monkeypatch.delenv("TEACHLAB_STUDY_FILE")
    get_settings.cache_clear()
    assert main(["pilot", "--day-seconds", "1"]) == 1
    assert "this study has no [[sessions]]" in capsys.readouterr().err
