"""`teachlab pilot` through studies beyond the paper's: a phase of several trials (the bots
send the trial /me gives), and action demonstrations (the bots set actions at the given
states and confirm each where the optimal action is shown), over HTTP and on the fast path,
and `teachlab power`'s plan from such a pilot's comparisons. The arm's bots over HTTP:
tests/api/test_actions_api.py, on the app it has started."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from app.analysis import analyse, plan_from_design
from app.analysis.report import analysis_json
from app.bots.local import run_local_pilot
from app.bots.pilot import run_pilot
from app.bots.power import contrast_powers
from app.bots.teachers import teacher_factory
from app.config import get_settings
from app.db import create_db_engine
from app.design import load_design
from app.models import Event, OptimalActionReveal, Participant, Submission
from app.services.integrity import verify_database

TESTS = Path(__file__).resolve().parent.parent
BOTS = 4  # one block: two of each group


@pytest.fixture
def study(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    path = TESTS / request.param
    for name in ("TEACHLAB_DATABASE_URL", "TEACHLAB_ADMIN_TOKEN"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("TEACHLAB_STUDY_FILE", str(path))
    get_settings.cache_clear()
    yield path
    get_settings.cache_clear()


def _stored(database: Path) -> tuple[list[Submission], int, list[str]]:
    engine = create_engine(f"sqlite:///{database}")
    try:
        with Session(engine) as session:
            submissions = list(session.scalars(select(Submission).order_by(Submission.id)))
            reveals = session.scalar(select(func.count()).select_from(OptimalActionReveal))
            groups = list(session.scalars(select(Participant.group)))
            return submissions, reveals or 0, groups
    finally:
        engine.dispose()


@pytest.mark.parametrize("study", ["trials_study.toml"], indirect=True)
def test_a_pilot_walks_every_trial_of_a_training_block(study: Path, tmp_path: Path) -> None:
    data = run_pilot(teacher_factory("random"), BOTS, 3, work_dir=tmp_path, concurrency=2)
    submissions, _, _ = _stored(tmp_path / "pilot.db")
    per_bot = [(s.phase, s.trial) for s in submissions if s.participant_id == 1]
    assert per_bot == [(1, 1), (2, 1), (2, 2), (2, 3), (3, 1)]
    assert len(data.records) == BOTS * 5 and {r.trial for r in data.records} == {1, 2, 3}
    engine = create_db_engine(f"sqlite:///{tmp_path / 'pilot.db'}")
    try:
        assert verify_database(engine).findings == ()
    finally:
        engine.dispose()


@pytest.mark.parametrize(
    ("study", "teacher"), [("actions_study.toml", "learner")], indirect=["study"]
)
def test_a_pilot_gives_actions_and_sees_the_optimal_ones_only_in_the_target_group(
    study: Path, teacher: str, tmp_path: Path
) -> None:
    design = load_design(study)
    data = run_pilot(teacher_factory(teacher), BOTS, 4, work_dir=tmp_path, concurrency=2)
    submissions, reveals, groups = _stored(tmp_path / "pilot.db")
    actions = [s for s in submissions if s.demonstration == "actions"]
    trials = sum(p.trials for p in design.phases if p.demonstration == "actions")
    assert len(actions) == BOTS * trials and all(s.action_error is not None for s in actions)
    # Two target bots confirm every action of every trial that shows the optimal one.
    shown = sum(
        p.trials * len(p.given_states or ())
        for n, p in enumerate(design.phases, start=1)
        if "optimal_action" in design.feedback(n, "target")
    )
    assert groups.count("target") == 2 and reveals == 2 * shown
    assert sum(r.action_error is not None for r in data.records) == len(actions)
    engine = create_db_engine(f"sqlite:///{tmp_path / 'pilot.db'}")
    try:
        assert verify_database(engine).findings == ()
        with Session(engine) as session:
            kinds = set(session.scalars(select(Event.kind)))
        assert "optimal_action_shown" in kinds
    finally:
        engine.dispose()
    # `teachlab power --from` plans each of the study's comparisons from the pilot's
    # analysis: the learners shown the optimal action improve, so each effect is planned for.
    document = analysis_json(analyse(data.records, plan_from_design(design), design.groups))
    powers = contrast_powers(document)
    assert [(row.label.split(":")[0], row.measure) for row in powers] == [
        ("training", "e_l2"),
        ("training", "e_rmse"),
    ]
    assert all(row.needed is not None and row.needed.n_per_group >= 2 for row in powers)
    # The fast path walks the same trials and gives every actions trial its action error.
    local = run_local_pilot(teacher_factory(teacher), BOTS, 4, design)
    assert [(r.phase, r.trial) for r in local] == [(r.phase, r.trial) for r in data.records]
    assert sum(r.action_error is not None for r in local) == len(actions)
