"""``teachlab verify``: a finished study is intact; a tampered row is reported by its id.

A small study is run through the API; then rows are changed behind the app's back, as
someone with the database file could, and the check must name each changed row.
"""

from __future__ import annotations

import pytest
from sqlalchemy import Engine, select, text
from sqlalchemy.orm import Session
from study_client import Enrolled

from app.cli import main
from app.models import Event, Submission
from app.services.events import event_hash
from app.services.integrity import Finding, verify_database

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

PHASES = 6


def _ids(engine: Engine, model: type[Event] | type[Submission]) -> list[int]:
    with Session(engine) as session:
        return list(session.scalars(select(model.id).order_by(model.id)))


def _tamper(engine: Engine, sql: str, **params: object) -> None:
    with engine.begin() as connection:
        assert connection.execute(text(sql), params).rowcount == 1


def test_an_untouched_study_is_intact(finished_study: list[Enrolled], engine: Engine) -> None:
    report = verify_database(engine)

    assert report.intact, report.findings
    assert report.submissions == 2 * PHASES
    assert report.events == len(_ids(engine, Event))
    with Session(engine) as session:
        last = session.scalar(select(Event.hash).order_by(Event.id.desc()).limit(1))
    assert report.chain_head == last


def test_an_edited_result_is_reported_with_its_id(
    finished_study: list[Enrolled], engine: Engine
) -> None:
    victim = _ids(engine, Submission)[5]
    _tamper(engine, "UPDATE submission SET e_rmse = e_rmse * 0.5 WHERE id = :id", id=victim)

    report = verify_database(engine)

    assert [(f.table, f.row_id) for f in report.findings] == [("submission", victim)]
    assert "e_rmse" in report.findings[0].problem


def test_edited_noise_is_not_the_participants_draw(
    finished_study: list[Enrolled], engine: Engine
) -> None:
    victim = _ids(engine, Submission)[2]
    # Recomputing theta~ and the errors from the new noise would hide it from the results
    # check: the noise must also be the participant's own seeded draw.
    _tamper(engine, "UPDATE submission SET noise = '[0.0, 0.0]' WHERE id = :id", id=victim)

    findings = verify_database(engine).findings

    assert {f.row_id for f in findings} == {victim}
    assert any("noise" in f.problem for f in findings)


def test_a_deleted_submission_is_reported_by_its_logged_event(
    finished_study: list[Enrolled], engine: Engine
) -> None:
    victim = _ids(engine, Submission)[0]
    with Session(engine) as session:
        logged = [
            event.id
            for event in session.scalars(select(Event).where(Event.kind == "submission"))
            if event.payload["submission_id"] == victim
        ]
    _tamper(engine, "DELETE FROM submission WHERE id = :id", id=victim)

    findings = verify_database(engine).findings

    assert list(findings) == [
        Finding("event", logged[0], f"logs submission {victim}, which is missing")
    ]


def test_an_edited_event_is_reported_with_its_id(
    finished_study: list[Enrolled], engine: Engine
) -> None:
    victim = _ids(engine, Event)[10]
    _tamper(engine, "UPDATE event SET phase = 5 WHERE id = :id", id=victim)

    findings = verify_database(engine).findings

    assert [(f.table, f.row_id) for f in findings] == [("event", victim)]
    assert "content" in findings[0].problem


def test_an_edited_event_with_a_recomputed_hash_breaks_the_next_link(
    finished_study: list[Enrolled], engine: Engine
) -> None:
    ids = _ids(engine, Event)
    victim, following = ids[7], ids[8]
    with Session(engine) as session:
        event = session.get(Event, victim)
        assert event is not None
        forged = event_hash(
            event.prev_hash,
            participant_id=event.participant_id,
            kind="blur",
            phase=event.phase,
            payload=event.payload,
            created_at=event.created_at,
        )
    _tamper(engine, "UPDATE event SET kind = 'blur', hash = :h WHERE id = :id", h=forged, id=victim)

    findings = verify_database(engine).findings

    assert [(f.table, f.row_id) for f in findings] == [("event", following)]
    assert f"event {victim}" in findings[0].problem


def test_a_deleted_event_is_reported_at_the_row_after_the_gap(
    finished_study: list[Enrolled], engine: Engine
) -> None:
    ids = _ids(engine, Event)
    with Session(engine) as session:
        # A row no submission refers to, so only the chain can tell it is gone.
        victim = session.scalar(select(Event.id).where(Event.kind == "trial_shown").limit(1))
    following = ids[ids.index(victim) + 1]
    _tamper(engine, "DELETE FROM event WHERE id = :id", id=victim)

    findings = verify_database(engine).findings

    assert [(f.table, f.row_id) for f in findings] == [("event", following)]
    assert "deleted" in findings[0].problem


def test_verify_exits_1_and_names_the_row(
    finished_study: list[Enrolled],
    engine: Engine,
    database_url: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["verify", "--db", database_url]) == 0
    assert "12 submissions recomputed" in capsys.readouterr().out

    victim = _ids(engine, Submission)[3]
    _tamper(engine, "UPDATE submission SET theta_k = 1.0 WHERE id = :id", id=victim)

    assert main(["verify", "--db", database_url]) == 1
    out = capsys.readouterr().out
    assert f"submission {victim}: theta_k is 1.0 but recomputes to" in out
    assert "1 problem(s)" in out
