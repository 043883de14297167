"""The dashboard's numbers for participants made through the real participant API."""

from __future__ import annotations

import math
import statistics
from datetime import timedelta

import pytest
from admin_helpers import WORST, check_score
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BEST, Enrolled, enrol, enrol_in_group, spec_score, submit

from app.db import utcnow
from app.models import Submission
from app.services import dashboard

PHASES = 6


@pytest.fixture
def study(client: TestClient, db: sessionmaker[Session]) -> dict[str, Enrolled]:
    """Four participants (one permuted block: two per group) at different stages.

    ``done`` finishes all six phases with the best points; ``mid`` submits P1 and P2 with
    the worst points and is in P3; the other two have only consented.
    """
    people = {name: enrol(client, db, f"PID-{name}") for name in ("done", "mid", "new1", "new2")}
    for phase in range(1, PHASES + 1):
        submit(client, people["done"], phase, BEST)
    submit(client, people["mid"], 1, WORST)
    submit(client, people["mid"], 2, WORST)
    return people


@pytest.mark.every_backend
def test_progress_counts_participants_by_group_and_phase(
    client: TestClient, bearer: dict[str, str], study: dict[str, Enrolled]
) -> None:
    progress = client.get("/api/admin/progress", headers=bearer).json()
    assert progress["totals"] == {"participants": 4, "completed": 1, "active": 3, "dropped_out": 0}
    # A permuted block of four holds two of each group.
    assert {g: c["participants"] for g, c in progress["by_group"].items()} == {
        "target": 2,
        "control": 2,
    }
    done, mid = study["done"].group, study["mid"].group
    assert progress["by_group"][done]["completed"] == 1
    phases = {p["phase"]: p for p in progress["phases"]}
    assert [phases[n]["skill"] for n in range(1, PHASES + 1)] == ["S1", "S2"] * 3
    assert phases[3]["guided_groups"] == ["target"]
    for number in (1, 2):
        expected = {"target": 0, "control": 0}
        expected[done] += 1
        expected[mid] += 1
        assert phases[number]["submitted"] == expected
    for number in range(3, PHASES + 1):
        assert phases[number]["submitted"] == {"target": 0, "control": 0} | {done: 1}
    # Working now: mid in P3, the two newcomers in P1; the finished one is in no phase.
    assert phases[3]["in_phase"] == {"target": 0, "control": 0} | {mid: 1}
    assert sum(phases[1]["in_phase"].values()) == 2
    assert sum(sum(p["in_phase"].values()) for p in progress["phases"]) == 3
    statuses = {p["external_id"]: p["status"] for p in progress["recent"]}
    assert statuses == {
        "PID-done": "completed",
        "PID-mid": "active",
        "PID-new1": "active",
        "PID-new2": "active",
    }


@pytest.mark.every_backend
def test_participants_silent_past_the_timeout_count_as_dropped_out(
    web_app: FastAPI, db: sessionmaker[Session], study: dict[str, Enrolled]
) -> None:
    design = web_app.state.design
    later = utcnow() + timedelta(minutes=design.inactivity_timeout_minutes + 1)
    with db() as session:
        progress = dashboard.progress(session, design, now=later)
    assert progress.totals.completed == 1
    assert progress.totals.active == 0
    assert progress.totals.dropped_out == 3
    assert sum(sum(p.in_phase.values()) for p in progress.phases) == 0


@pytest.mark.every_backend
def test_results_summarise_index_and_error_by_group_and_phase(
    client: TestClient, bearer: dict[str, str], study: dict[str, Enrolled]
) -> None:
    results = client.get("/api/admin/results", headers=bearer).json()
    assert results["n_submissions"] == 8
    done, mid = study["done"].group, study["mid"].group
    by_phase = {p["phase"]: p for p in results["phases"]}
    for phase in range(1, PHASES + 1):
        cells = {c["group"]: c for c in by_phase[phase]["measures"]["abs_det_phibar"]}
        assert cells[done]["n"] == (2 if phase <= 2 and done == mid else 1)
    for phase in range(3, PHASES + 1):
        cells = {c["group"]: c for c in by_phase[phase]["measures"]["abs_det_phibar"]}
        # The best points reach the box's maximum |det Phibar| = 1 (SPEC section 2).
        assert cells[done]["mean"] == pytest.approx(1.0)
    p1 = {c["group"]: c for c in by_phase[1]["measures"]["abs_det_phibar"]}
    if done == mid:
        # One group holds |det| = 1 and 0: mean 1/2, sd of two values 1/sqrt(2).
        assert p1[done]["mean"] == pytest.approx(0.5)
        assert p1[done]["sd"] == pytest.approx(1 / math.sqrt(2))
    else:
        assert p1[mid]["mean"] == pytest.approx(0.0, abs=1e-12)
        assert p1[mid]["sd"] is None, "no sd of a single value"
    for phase in by_phase.values():
        for cell in phase["measures"]["e_rmse"]:
            assert cell["n"] == 0 or cell["mean"] >= 0


def test_a_participants_page_lists_submissions_score_checks_and_timings(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    guided = enrol_in_group(client, db, "target")
    for phase in (1, 2):
        submit(client, guided, phase, BEST)
    tried = [WORST, BEST, [{"q": math.pi / 2, "qd": 0.0}, {"q": 0.0, "qd": 2.0}]]
    scores = [check_score(client, guided, points) for points in tried]
    submit(client, guided, 3, BEST)

    detail = client.get(f"/api/admin/participants/{guided.participant_id}", headers=bearer).json()
    assert detail["participant"]["group"] == "target"
    assert detail["participant"]["current_phase"] == 4
    assert detail["participant"]["status"] == "active"
    assert [s["phase"] for s in detail["submissions"]] == [1, 2, 3]
    assert [s["guided"] for s in detail["submissions"]] == [False, False, True]
    checks = detail["score_checks"]
    assert [c["phase"] for c in checks] == [3, 3, 3]
    assert [c["score"] for c in checks] == pytest.approx([spec_score(p) for p in tried])
    assert scores == pytest.approx([spec_score(p) for p in tried])
    assert checks[1]["points"] == [[p["q"], p["qd"]] for p in BEST]
    times = [c["created_at"] for c in checks]
    assert times == sorted(times)
    first = detail["submissions"][0]
    assert first["submitted_at"].endswith(("Z", "+00:00")), "timestamps are UTC"
    assert {"seconds_from_display", "seconds_from_first_move", "shown_at"} <= set(first)
    kinds = [e["kind"] for e in detail["events"]]
    assert kinds.count("score_check") == 3


def test_the_participant_page_renders_their_record(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    person = enrol(client, db, "PID-page")
    submit(client, person, 1, BEST)
    page = client.get(f"/admin/participants/{person.participant_id}", headers=bearer)
    assert page.status_code == 200
    assert "PID-page" in page.text
    # (pi/2, 5) is shown in degrees: 90.0°.
    assert "90.0°" in page.text


def test_an_unknown_participant_is_404(client: TestClient, bearer: dict[str, str]) -> None:
    response = client.get("/api/admin/participants/999", headers=bearer)
    assert response.status_code == 404
    assert "999" in response.json()["detail"]
    assert client.get("/admin/participants/999", headers=bearer).status_code == 404


@pytest.mark.every_backend
def test_results_are_the_sample_mean_and_sd_of_what_was_stored(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    people = [enrol(client, db, f"PID-{i}") for i in range(7)]
    for i, person in enumerate(people):
        submit(client, person, 1, [{"q": 0.2 + 0.2 * i, "qd": 4.0 - i}, {"q": -1.1, "qd": 0.5 * i}])
    stored: dict[str, dict[str, list[float]]] = {}
    with db() as session:
        for row in session.scalars(select(Submission).join(Submission.participant)):
            values = stored.setdefault(row.participant.group, {"abs_det_phibar": [], "e_rmse": []})
            values["abs_det_phibar"].append(row.abs_det_phibar)
            values["e_rmse"].append(row.e_rmse)
    results = client.get("/api/admin/results", headers=bearer).json()
    p1 = next(p for p in results["phases"] if p["phase"] == 1)
    for measure in ("abs_det_phibar", "e_rmse"):
        for cell in p1["measures"][measure]:
            values = stored[cell["group"]][measure]
            assert cell["n"] == len(values)
            assert cell["mean"] == pytest.approx(statistics.mean(values), rel=1e-12)
            assert cell["sd"] == pytest.approx(statistics.stdev(values), rel=1e-9)


def test_a_participant_is_found_by_recruiter_id_or_number(
    browser_client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    person = enrol(browser_client, db, "5f3a-prolific")
    page = f"/admin/participants/{person.participant_id}"
    for query in ("5f3a-prolific", str(person.participant_id), f"#{person.participant_id}"):
        found = browser_client.get("/admin/find", params={"q": query}, headers=bearer)
        assert found.status_code == 303, query
        assert found.headers["location"] == page
    missing = browser_client.get("/admin/find", params={"q": "nobody"}, headers=bearer)
    assert missing.status_code == 404
    assert "nobody" in missing.json()["detail"]
