"""Apps of one study share its participant router; each still validates for its own study
and counts its own requests."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from fastapi.testclient import TestClient
from study_client import BASE_URL, ORDINARY, ordinary_points

from app.config import Settings
from app.db import Base, create_db_engine
from app.design import load_design
from app.main import create_app
from app.routes.api import participant_router

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@contextmanager
def _client(tmp_path: Path, name: str, study: str) -> Iterator[TestClient]:
    """A client of a new app of ``study`` on a new database, at most one enrolment a minute."""
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / name}.db",
        study_file=STUDIES / study,
        admin_token="test-admin-token-0123456789abcdef",
        enrolments_per_minute=1,
    )
    tables = create_db_engine(settings.database_url)
    Base.metadata.create_all(tables)
    tables.dispose()
    app = create_app(settings)
    try:
        with TestClient(app, base_url=BASE_URL) as client:
            yield client
    finally:
        app.state.engine.dispose()


def test_equal_designs_share_one_router_and_other_designs_get_their_own() -> None:
    paper = load_design(STUDIES / "paper.toml")
    arm = load_design(STUDIES / "arm.toml")
    assert participant_router(paper) is participant_router(load_design(STUDIES / "paper.toml"))
    assert participant_router(arm) is not participant_router(paper)


def test_apps_of_one_study_count_their_own_enrolments(tmp_path: Path) -> None:
    with _client(tmp_path, "first", "paper.toml") as first:
        assert first.post("/api/participants", json={"consent": True}).status_code == 201
        assert first.post("/api/participants", json={"consent": True}).status_code == 429
        # A second app of the same study, on the same router: its limit is untouched.
        with _client(tmp_path, "second", "paper.toml") as second:
            assert second.post("/api/participants", json={"consent": True}).status_code == 201


def test_apps_of_two_studies_built_in_turn_each_validate_their_own_via_points(
    tmp_path: Path,
) -> None:
    arm_points = ordinary_points("arm", load_design(STUDIES / "arm.toml").points_per_trial)
    with (
        _client(tmp_path, "paper", "paper.toml") as paper,
        _client(tmp_path, "arm", "arm.toml") as arm,
        _client(tmp_path, "paper-again", "paper.toml") as paper_again,
    ):
        for client, own, other in (
            (paper, ORDINARY, arm_points),
            (arm, arm_points, ORDINARY),
            (paper_again, ORDINARY, arm_points),
        ):
            token = client.post("/api/participants", json={"consent": True}).json()["token"]
            headers = {"Authorization": f"Bearer {token}"}
            state = client.get("/api/participants/me", headers=headers).json()
            body = {"phase": state["phase"]}
            refused = client.put(
                "/api/participants/me/draft", json={**body, "points": other}, headers=headers
            )
            assert refused.status_code == 422, refused.text
            saved = client.put(
                "/api/participants/me/draft", json={**body, "points": own}, headers=headers
            )
            assert saved.status_code == 204, saved.text
