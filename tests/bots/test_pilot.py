"""The whole pipeline: bots -> HTTP API -> database -> export -> analysis."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.analysis import SubmissionRecord, analyse, plan_from_design
from app.bots.local import run_local_pilot
from app.bots.pilot import PilotData, run_pilot
from app.bots.teachers import teacher_factory
from app.db import create_db_engine
from app.design import default_design
from app.models import Event, Participant, Submission
from app.services.integrity import verify_database
from app.teaching import evaluate_demonstration, get_skill

LEARNERS = 12
SEED = 5

# The tests share one pilot of twelve learners over HTTP, tens of seconds on two cores.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def learner_pilot(tmp_path_factory: pytest.TempPathFactory) -> tuple[PilotData, Path]:
    """A pilot of learners in-process; its data and its database file."""
    work_dir = tmp_path_factory.mktemp("pilot")
    data = run_pilot(
        teacher_factory("learner", retention=0.3, transfer=0.5),
        LEARNERS,
        SEED,
        work_dir=work_dir,
        concurrency=4,
    )
    return data, work_dir / "pilot.db"


def stored(database: Path) -> tuple[list[Participant], list[Submission], list[Event]]:
    engine = create_engine(f"sqlite:///{database}")
    try:
        with Session(engine) as session:
            return (
                list(session.scalars(select(Participant).order_by(Participant.id))),
                list(session.scalars(select(Submission).order_by(Submission.id))),
                list(session.scalars(select(Event).order_by(Event.id))),
            )
    finally:
        engine.dispose()


def test_every_bot_completes_every_phase(learner_pilot: tuple[PilotData, Path]) -> None:
    data, database = learner_pilot
    participants, submissions, _ = stored(database)
    assert len(participants) == LEARNERS
    assert all(p.completed_at is not None for p in participants)
    assert len(submissions) == len(data.records) == LEARNERS * default_design().phases_total
    groups = [p.group for p in participants]
    assert groups.count("target") == groups.count("control") == LEARNERS // 2


def test_score_is_asked_only_in_the_target_groups_guided_trial(
    learner_pilot: tuple[PilotData, Path],
) -> None:
    data, database = learner_pilot
    participants, _, events = stored(database)
    group = {p.id: p.group for p in participants}
    checks = [e for e in events if e.kind == "score_check"]
    assert len(checks) == data.score_checks > 0
    assert {(group[e.participant_id], e.phase) for e in checks} == {("target", 3)}
    per_participant = np.bincount([e.participant_id for e in checks])
    assert per_participant.max() <= 30


def test_stored_results_recompute_from_points_and_noise(
    learner_pilot: tuple[PilotData, Path],
) -> None:
    _, database = learner_pilot
    _, submissions, _ = stored(database)
    for row in submissions:
        again = evaluate_demonstration(
            get_skill(row.skill), row.points, row.noise, v_max=row.v_max, lam=row.lam
        )
        assert row.abs_det_phibar == pytest.approx(again.abs_det_phibar, rel=1e-12, abs=1e-15)
        assert row.score == pytest.approx(again.score, rel=1e-12, abs=1e-13)
        assert (row.theta_k, row.theta_d) == pytest.approx(again.theta, rel=1e-12)
        assert row.e_rmse == pytest.approx(again.e_rmse, rel=1e-12)
        assert row.e_l2 == pytest.approx(again.e_l2, rel=1e-12)
        assert row.diverged == again.diverged
        np.testing.assert_allclose(row.phibar, again.phibar, rtol=1e-12, atol=1e-15)


def test_pilot_database_passes_the_integrity_check(
    learner_pilot: tuple[PilotData, Path],
) -> None:
    # teachlab verify: every submission recomputed, noise redrawn from its seed, event chain.
    _, database = learner_pilot
    engine = create_db_engine(f"sqlite:///{database}")
    try:
        report = verify_database(engine)
    finally:
        engine.dispose()
    assert report.submissions == LEARNERS * default_design().phases_total
    assert report.intact, [str(finding) for finding in report.findings]


def test_learners_show_the_guidance_effect(learner_pilot: tuple[PilotData, Path]) -> None:
    data, _ = learner_pilot
    analysis = analyse(data.records, plan_from_design(default_design()))
    guidance = next(
        c for c in analysis.comparisons if c.name == "guidance" and c.measure == "abs_det_phibar"
    )
    target, control = guidance.samples
    assert target.summary.mean > control.summary.mean + 0.2
    assert guidance.test is not None and guidance.test.p < 0.05


def test_http_pilot_stores_what_the_fast_path_computes(
    learner_pilot: tuple[PilotData, Path],
) -> None:
    # Same seed: same groups, same teachers, so the same points and |det Phibar| (the noise
    # is the server's own, so E_RMSE may differ).
    data, _ = learner_pilot
    local = run_local_pilot(
        teacher_factory("learner", retention=0.3, transfer=0.5), LEARNERS, SEED, default_design()
    )

    def key(records: list[SubmissionRecord], arrival: Callable[[str], int]) -> list[tuple]:
        return sorted(
            (arrival(r.participant_id), r.group, r.phase, round(r.abs_det_phibar, 12))
            for r in records
        )

    # Bots consent one after another: database ids 1..N and local ids bot-1..bot-N.
    assert key(data.records, int) == key(local, lambda pid: int(pid.removeprefix("bot-")))


def test_pilots_repeat_with_the_same_seed(tmp_path: Path) -> None:
    novice = teacher_factory("novice")

    def points(seed: int, folder: str) -> list[tuple[str, int, list[list[float]]]]:
        run_pilot(novice, 2, seed, work_dir=tmp_path / folder, concurrency=2)
        participants, submissions, _ = stored(tmp_path / folder / "pilot.db")
        group = {p.id: (p.external_id.rsplit("-", 1)[1], p.group) for p in participants}
        return sorted((*group[s.participant_id], s.phase, s.points) for s in submissions)

    first = points(11, "first")
    assert points(11, "again") == first
    assert points(12, "other") != first
