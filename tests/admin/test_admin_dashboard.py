"""The dashboard's numbers for participants made through the real participant API."""

from __future__ import annotations

import math
from datetime import timedelta

import pytest
from admin_helpers import BEST_POINTS, WORST_POINTS, check_score, enrol, submit
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from app.db import utcnow
from app.services import dashboard

PHASES = 6


def _group_of(client: TestClient, bearer: dict[str, str], pid: int) -> str:
    return client.get(f"/api/admin/participants/{pid}", headers=bearer).json()["participant"][
        "group"
    ]


def _ids(client: TestClient, bearer: dict[str, str]) -> list[int]:
    return [p["id"] for p in client.get("/api/admin/progress", headers=bearer).json()["recent"]]


@pytest.fixture
def study(client: TestClient, bearer: dict[str, str]) -> dict[str, dict]:
    """Four participants (one permuted block: two per group) at different stages.

    ``done`` finishes all six phases with the best points; ``mid`` submits P1 and P2 with
    the worst points and is in P3; the other two have only consented.
    """
    done = enrol(client, "PID-done")
    for phase in range(1, PHASES + 1):
        submit(client, done, phase, BEST_POINTS)
    mid = enrol(client, "PID-mid")
    submit(client, mid, 1, WORST_POINTS)
    submit(client, mid, 2, WORST_POINTS)
    enrol(client, "PID-new-1")
    enrol(client, "PID-new-2")
    ids = {
        p["external_id"]: p
        for p in client.get("/api/admin/progress", headers=bearer).json()["recent"]
    }
    return ids


def test_progress_counts_participants_by_group_and_phase(
    client: TestClient, bearer: dict[str, str], study: dict[str, dict]
) -> None:
    progress = client.get("/api/admin/progress", headers=bearer).json()
    assert progress["totals"] == {"participants": 4, "completed": 1, "active": 3, "dropped_out": 0}
    # A permuted block of four holds two of each group.
    assert {g: c["participants"] for g, c in progress["by_group"].items()} == {
        "target": 2,
        "control": 2,
    }
    done_group = study["PID-done"]["group"]
    mid_group = study["PID-mid"]["group"]
    assert progress["by_group"][done_group]["completed"] == 1
    phases = {p["phase"]: p for p in progress["phases"]}
    assert sorted(phases) == list(range(1, PHASES + 1))
    assert [phases[n]["skill"] for n in range(1, 7)] == ["S1", "S2", "S1", "S2", "S1", "S2"]
    assert phases[3]["guided_groups"] == ["target"]
    for number in (1, 2):
        submitted = phases[number]["submitted"]
        assert sum(submitted.values()) == 2
        assert submitted[done_group] >= 1 and submitted[mid_group] >= 1
    for number in (3, 4, 5, 6):
        assert sum(phases[number]["submitted"].values()) == 1
        assert phases[number]["submitted"][done_group] == 1
    # Working now: mid in P3, the two newcomers in P1; the finished one is in no phase.
    assert phases[3]["in_phase"][mid_group] == 1
    assert sum(phases[1]["in_phase"].values()) == 2
    assert sum(sum(p["in_phase"].values()) for p in progress["phases"]) == 3
    statuses = {p["external_id"]: p["status"] for p in progress["recent"]}
    assert statuses == {
        "PID-done": "completed",
        "PID-mid": "active",
        "PID-new-1": "active",
        "PID-new-2": "active",
    }


def test_participants_silent_past_the_timeout_count_as_dropped_out(
    admin_app: FastAPI, study: dict[str, dict]
) -> None:
    design = admin_app.state.design
    later = utcnow() + timedelta(minutes=design.inactivity_timeout_minutes + 1)
    with Session(admin_app.state.engine) as session:
        progress = dashboard.progress(session, design, now=later)
    assert progress.totals.completed == 1
    assert progress.totals.active == 0
    assert progress.totals.dropped_out == 3
    assert sum(sum(p.in_phase.values()) for p in progress.phases) == 0


def test_results_summarise_index_and_error_by_group_and_phase(
    client: TestClient, bearer: dict[str, str], study: dict[str, dict]
) -> None:
    results = client.get("/api/admin/results", headers=bearer).json()
    assert results["n_submissions"] == 8
    done_group = study["PID-done"]["group"]
    mid_group = study["PID-mid"]["group"]
    by_phase = {p["phase"]: p for p in results["phases"]}
    for phase in range(1, PHASES + 1):
        cells = {c["group"]: c for c in by_phase[phase]["measures"]["abs_det_phibar"]}
        # The best points reach the box's maximum |det Phibar| = 1 (SPEC section 2).
        assert cells[done_group]["n"] == 1
        assert cells[done_group]["mean"] == pytest.approx(1.0)
    p1 = {c["group"]: c for c in by_phase[1]["measures"]["abs_det_phibar"]}
    if done_group == mid_group:
        # One group: the mean of 1 and 0, sd of two values = 1/sqrt(2).
        assert p1[done_group]["n"] == 2
        assert p1[done_group]["mean"] == pytest.approx(0.5)
        assert p1[done_group]["sd"] == pytest.approx(2**-0.5)
    else:
        assert p1[mid_group]["mean"] == pytest.approx(0.0, abs=1e-12)
        assert p1[mid_group]["sd"] is None
    for phase in by_phase.values():
        for cell in phase["measures"]["e_rmse"]:
            assert cell["n"] == 0 or cell["mean"] >= 0


def test_a_participants_page_lists_submissions_score_checks_and_timings(
    client: TestClient, bearer: dict[str, str]
) -> None:
    # A permuted block of four holds two target places, so one of three arrivals has one.
    for attempt in range(3):
        participant = enrol(client, f"PID-{attempt}")
        pid = _ids(client, bearer)[0]
        if _group_of(client, bearer, pid) == "target":
            break
    for phase in (1, 2):
        submit(client, participant, phase, BEST_POINTS)
    tried = [WORST_POINTS, BEST_POINTS, [{"q": math.pi / 2, "qd": 0.0}, {"q": 0.0, "qd": 2.0}]]
    scores = [check_score(client, participant, points) for points in tried]
    submit(client, participant, 3, BEST_POINTS)

    detail = client.get(f"/api/admin/participants/{pid}", headers=bearer).json()
    assert detail["participant"]["group"] == "target"
    assert detail["participant"]["current_phase"] == 4
    assert [s["phase"] for s in detail["submissions"]] == [1, 2, 3]
    assert [s["guided"] for s in detail["submissions"]] == [False, False, True]
    checks = detail["score_checks"]
    assert [c["score"] for c in checks] == pytest.approx(scores)
    assert [c["phase"] for c in checks] == [3, 3, 3]
    assert checks[1]["points"] == [[p["q"], p["qd"]] for p in BEST_POINTS]
    times = [c["created_at"] for c in checks]
    assert times == sorted(times)
    # phibar = (sin q, qd / V) / sqrt(2): det = (1/2)(sin(pi/2) * 2/5) = 0.2, score 20.
    assert scores[2] == pytest.approx(20.0)
    first = detail["submissions"][0]
    assert first["submitted_at"].endswith(("Z", "+00:00"))
    assert {"seconds_from_display", "seconds_from_first_move", "shown_at"} <= set(first)


def test_an_unknown_participant_is_404(client: TestClient, bearer: dict[str, str]) -> None:
    response = client.get("/api/admin/participants/999", headers=bearer)
    assert response.status_code == 404
    assert "999" in response.json()["detail"]
