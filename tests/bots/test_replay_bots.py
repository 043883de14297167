"""The bots through a study with the replay: the scripted participant and ``teachlab pilot``
fetch the learnt movement where a trial gives it and go on, to the end of the study.

The study has one trial per phase and the replay in both, the last phase's for the target
group only, so that a replay also stands between the last submission and the end.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from pydantic import SecretStr
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.bots.pilot import run_pilot
from app.bots.scripted import RequestLog, ScriptedParticipant
from app.bots.teachers import teacher_factory
from app.config import get_settings
from app.db import migrate_to_head
from app.main import create_app
from app.models import Event, Participant, Submission

STUDY = """\
skills = ["S1", "S2"]
points_per_trial = 2

[[phases]]
skill = "S1"
[phases.feedback]
target = ["replay"]
control = ["replay"]

[[phases]]
skill = "S2"
[phases.feedback]
target = ["replay"]
"""


@pytest.fixture
def replay_study(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    path = tmp_path / "replay.toml"
    path.write_text(STUDY, encoding="utf-8")
    for name in ("TEACHLAB_ADMIN_TOKEN", "TEACHLAB_DATABASE_URL"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("TEACHLAB_STUDY_FILE", str(path))
    get_settings.cache_clear()
    yield path
    get_settings.cache_clear()


def _stored(database: Path) -> tuple[list[Participant], list[Submission], list[Event]]:
    engine = create_engine(f"sqlite:///{database}")
    try:
        with Session(engine) as session:
            return (
                list(session.scalars(select(Participant))),
                list(session.scalars(select(Submission).order_by(Submission.id))),
                list(session.scalars(select(Event).where(Event.kind == "replay_continued"))),
            )
    finally:
        engine.dispose()


def _replays_of(participants: list[Participant]) -> int:
    return sum(2 if who.group == "target" else 1 for who in participants)


def test_the_scripted_participant_watches_every_replay_and_completes(
    replay_study: Path, tmp_path: Path
) -> None:
    url = f"sqlite:///{tmp_path / 'study.db'}"
    migrate_to_head(url)
    settings = get_settings().model_copy(
        update={"database_url": url, "admin_token": SecretStr("a" * 43)}
    )
    app = create_app(settings)
    log = RequestLog()

    async def run() -> list[bool]:
        transport = httpx.ASGITransport(app=app)
        completed = []
        for name in ("bot-1", "bot-2"):
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
                participant = ScriptedParticipant(client, log, name, np.random.default_rng(1))
                completed.append((await participant.run()).completed)
        return completed

    try:
        assert asyncio.run(run()) == [True, True]
    finally:
        app.state.engine.dispose()
    assert log.errors == []
    participants, submissions, continued = _stored(tmp_path / "study.db")
    assert all(who.completed_at is not None for who in participants)
    assert len(log.seconds["learnt"]) == len(log.seconds["continue"]) == _replays_of(participants)
    groups = {who.id: who.group for who in participants}
    replayed = [s for s in submissions if s.phase == 1 or groups[s.participant_id] == "target"]
    assert all(s.feedback_seconds is not None and s.feedback_seconds >= 0 for s in replayed)
    assert len(continued) == len(replayed)


def test_the_pilot_walks_a_study_with_the_replay_end_to_end(
    replay_study: Path, tmp_path: Path
) -> None:
    data = run_pilot(teacher_factory("random"), 4, 3, work_dir=tmp_path, concurrency=2)
    assert len(data.records) == 4 * 2
    participants, submissions, continued = _stored(tmp_path / "pilot.db")
    assert len(participants) == 4 and all(who.completed_at for who in participants)
    assert len(continued) == _replays_of(participants)
    assert sum(s.feedback_seconds is not None for s in submissions) == len(continued)
