"""|det Phibar| is not a measure of an actions trial (SPEC section 7): its states are the
study's, not the participant's, so the same number stands for every participant. The
dashboard's results give it no mean there, and the analysis's per-phase table writes n/a,
while a states trial of the same study keeps it; the dashboard says which phases have none
and describes each kind of phase."""

from __future__ import annotations

import re
from collections.abc import Iterator
from html import unescape
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from study_client import ORDINARY, app_on, enrol_in_group, submit

from app.analysis import AnalysisPlan, SubmissionRecord, analyse
from app.analysis.report import report_tables
from app.config import Settings

# P1 via points, P2 torques at two given states; nobody is shown anything.
STUDY = """
skills = ["S1", "S2"]
points_per_trial = 2

[[phases]]
skill = "S1"

[[phases]]
skill = "S1"
demonstration = "actions"
given_states = [{q = 0.5, qd = -1.0}, {q = -1.0, qd = 2.0}]
u_max = 20.0
"""
SUBMIT = "/api/participants/me/demonstrations"


@pytest.fixture
def web_app(settings: Settings, engine: Engine, tmp_path: Path) -> Iterator[FastAPI]:
    study_file = tmp_path / "actions_measures.toml"
    study_file.write_text(STUDY, encoding="utf-8")
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    yield application
    application.state.engine.dispose()


def test_the_dashboard_gives_an_actions_trial_no_mean_of_det_phibar(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    for group, torques in (("target", [3.0, -4.0]), ("target", [1.0, 2.0]), ("control", [0, 5])):
        who = enrol_in_group(client, db, group)
        submit(client, who, 1, ORDINARY)
        body = {"phase": 2, "actions": torques}
        response = client.post(SUBMIT, json=body, headers=who.headers)
        assert response.status_code == 201, response.text

    states, actions = client.get("/api/admin/results", headers=bearer).json()["phases"]
    target_states = next(c for c in states["measures"]["abs_det_phibar"] if c["group"] == "target")
    assert target_states["n"] == 2 and target_states["mean"] is not None
    for cell in actions["measures"]["abs_det_phibar"]:
        assert (cell["mean"], cell["sd"]) == (None, None)
    assert [c["n"] for c in actions["measures"]["abs_det_phibar"]] == [2, 1]
    # E_RMSE is the learnt movement's, which an actions trial has.
    target_actions = next(c for c in actions["measures"]["e_rmse"] if c["group"] == "target")
    assert target_actions["n"] == 2 and target_actions["mean"] > 0


def _text(html: str) -> str:
    """A page's text, tags dropped and white space collapsed."""
    return " ".join(unescape(re.sub(r"<[^>]+>", " ", html)).split())


def test_the_dashboard_describes_each_kind_of_phase_and_which_have_no_det_phibar(
    client: TestClient, settings: Settings, engine: Engine, bearer: dict[str, str]
) -> None:
    page = _text(client.get("/admin", headers=bearer).text)
    assert (
        "P1: 2 via points per trial chosen by the participant, noise σ = 0.1 on the teacher's "
        "actions, velocity box ±5.0 rad/s; P2: actions set by the participant at 2 given "
        "states per trial, |u| ≤ 20 N m, no noise (the learner gets the actions as set) · "
        "1 trial per phase · blocks of 4"
    ) in page
    assert "P2: actions at the study's given states, so no |det Φ̄|" in page
    paper = app_on(settings, engine)  # the paper's footnote as it has always read
    with TestClient(paper) as paper_client:
        paper_page = _text(paper_client.get("/admin", headers=bearer).text)
    paper.state.engine.dispose()
    assert "Noise σ = 0.1 · 2 via points per trial · velocity box ±5.0 rad/s · blocks of 4" in (
        paper_page
    )
    assert "given states" not in paper_page and "so no |det" not in paper_page


def test_the_per_phase_table_writes_n_a_for_det_phibar_of_an_actions_phase() -> None:
    plan = AnalysisPlan(
        ("S1", "S1"), (), baseline_phases=(1,), phase_demonstrations=("states", "actions")
    )
    records = [
        SubmissionRecord(pid, group, phase, 0.3 if phase == 1 else 0.27, 1.0 + n, False)
        for n, (pid, group) in enumerate((("a", "target"), ("b", "control")))
        for phase in (1, 2)
    ]
    analysis = analyse(records, plan)
    assert {(s.phase, s.measure) for s in analysis.phases} == {
        (1, "abs_det_phibar"),
        (1, "e_rmse"),
        (2, "e_rmse"),
    }
    table = next(t for t in report_tables(analysis) if t.title == "Per phase and group")
    by_row = {(row[0], row[2]): row for row in table.rows}
    assert by_row[("P2", "target")][3] == "n/a"
    assert by_row[("P1", "target")][3].startswith("0.300")
    assert "n/a: |det Phibar| scores the states a participant chose" in table.note


def test_a_participants_record_gives_each_trials_actions_at_its_given_states(
    client: TestClient, db: sessionmaker[Session], bearer: dict[str, str]
) -> None:
    who = enrol_in_group(client, db, "target")
    submit(client, who, 1, ORDINARY)
    response = client.post(SUBMIT, json={"phase": 2, "actions": [3.5, -4.25]}, headers=who.headers)
    assert response.status_code == 201, response.text

    path = f"/api/admin/participants/{who.participant_id}"
    states, actions = client.get(path, headers=bearer).json()["submissions"]
    assert (states["demonstration"], states["actions"], states["action_bound"]) == (
        "states",
        None,
        None,
    )
    assert [(s["trial"], s["session"]) for s in (states, actions)] == [(1, 1), (1, 1)]
    assert actions["demonstration"] == "actions"
    assert actions["points"] == [{"q": 0.5, "qd": -1.0}, {"q": -1.0, "qd": 2.0}]
    assert actions["actions"] == [3.5, -4.25]
    assert actions["action_bound"] == 20.0
    # The experimenter's page shows each given state with the torque set there.
    page = client.get(f"/admin/participants/{who.participant_id}", headers=bearer).text
    assert "(28.6°, -1.00 rad/s) → 3.50 N·m" in page
    assert "(-57.3°, 2.00 rad/s) → -4.25 N·m" in page
