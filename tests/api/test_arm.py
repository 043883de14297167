"""The participant API of a study of the two-link arm (studies/arm.toml, SPEC section 6).

A via point is named by the arm's coordinates (px, py, pxd, pyd); the numbers expected here
come from SPEC section 6's formulas (features, ridge, the index), not from app.teaching.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select, text
from sqlalchemy.orm import Session, sessionmaker
from study_client import ARM_ORDINARY, BASE_URL, app_on, enrol_in_group, submit

from app.config import Settings
from app.models import Draft, Event, Submission
from app.services.export import codebook_markdown, iter_table
from app.services.integrity import verify_database

ARM_STUDY = Path(__file__).resolve().parents[2] / "studies" / "arm.toml"
COORDINATES = ("px", "py", "pxd", "pyd")
V = 1.5
THETA_A1 = np.array([[-1, 0, -3, 0, 0.8], [0, -1, 0, -3, 1.2]], dtype=float)
# SPEC section 6: the machine teacher's best 5 points have |det Phibar| of about 0.1727.
OPTIMUM_VOLUME = 0.1727
# A point inside the box px, py in [0, 2] but beyond the reach |p| <= 2 m.
BEYOND_REACH = {"px": 1.8, "py": 1.8, "pxd": 0.0, "pyd": 0.0}
SAME_SITE = {"Origin": BASE_URL}


@pytest.fixture
def arm_app(settings: Settings, engine: Engine) -> Iterator[FastAPI]:
    application = app_on(settings.model_copy(update={"study_file": ARM_STUDY}), engine)
    yield application


@pytest.fixture
def arm_client(arm_app: FastAPI) -> Iterator[TestClient]:
    with TestClient(arm_app, base_url=BASE_URL) as test_client:
        yield test_client


def _phibar(points: list[dict[str, float]]) -> np.ndarray:
    """Phibar (N x 5) of SPEC section 6: (px/2, py/2, pxd/V, pyd/V, 1) / sqrt 5."""
    rows = [(p["px"] / 2, p["py"] / 2, p["pxd"] / V, p["pyd"] / V, 1.0) for p in points]
    return np.array(rows) / math.sqrt(5)


def test_the_state_names_the_robot_and_every_coordinates_range(
    arm_client: TestClient, db: sessionmaker[Session]
) -> None:
    participant = enrol_in_group(arm_client, db, "target")
    state = arm_client.get("/api/participants/me", headers=participant.headers).json()
    assert state["robot"] == "arm"
    assert (state["skill"], state["points_per_trial"]) == ("A1", 5)
    assert state["domain"] == {"px": [0, 2], "py": [0, 2], "pxd": [-V, V], "pyd": [-V, V]}

    robot = arm_client.get("/api/robot").json()
    assert (robot["kind"], robot["max_reach"], robot["link_lengths"]) == ("arm", 2.0, [1, 1])
    ranges = {c["name"]: c["range"] for c in robot["coordinates"]}
    assert ranges == state["domain"]


def test_a_draft_round_trips_by_coordinate_name(
    arm_client: TestClient, db: sessionmaker[Session]
) -> None:
    participant = enrol_in_group(arm_client, db, "control")
    saved = arm_client.put(
        "/api/participants/me/draft",
        json={"phase": 1, "points": ARM_ORDINARY},
        headers=participant.headers,
    )
    assert saved.status_code == 204, saved.text
    state = arm_client.get("/api/participants/me", headers=participant.headers).json()
    assert state["draft"] == ARM_ORDINARY


@pytest.mark.parametrize(
    ("method", "path", "body"),
    [
        ("put", "/api/participants/me/draft", {"phase": 1}),
        ("post", "/api/participants/me/demonstrations", {"phase": 1}),
        ("post", "/api/participants/me/score", {}),
    ],
)
def test_a_point_beyond_the_reach_is_refused_with_why(
    arm_client: TestClient,
    db: sessionmaker[Session],
    method: str,
    path: str,
    body: dict[str, int],
) -> None:
    participant = enrol_in_group(arm_client, db, "target")
    points = [*ARM_ORDINARY[:2], BEYOND_REACH, *ARM_ORDINARY[3:]]
    response = arm_client.request(
        method, path, json={**body, "points": points}, headers=participant.headers
    )
    assert response.status_code == 422
    [problem] = response.json()["errors"]
    assert problem["field"] == "points[2]"
    assert "reachable workspace" in problem["message"] and "2.54558 m" in problem["message"]
    with db() as session:
        assert session.scalars(select(Submission)).all() == []
        assert session.scalars(select(Draft)).all() == []


def test_pendulum_coordinates_are_refused_by_name(
    arm_client: TestClient, db: sessionmaker[Session]
) -> None:
    participant = enrol_in_group(arm_client, db, "control")
    points = [{"q": 0.5, "qd": 1.0}] * 5
    response = arm_client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 1, "points": points},
        headers=participant.headers,
    )
    assert response.status_code == 422
    assert "points[0].px" in response.json()["detail"]


def test_a_submission_stores_the_arms_points_noise_and_learnt_theta(
    arm_client: TestClient, db: sessionmaker[Session]
) -> None:
    participant = enrol_in_group(arm_client, db, "control")
    submit(arm_client, participant, 1, ARM_ORDINARY)
    with db() as session:
        row = session.scalars(select(Submission)).one()
    assert (row.robot, row.skill, row.theta_k, row.theta_d) == ("arm", "A1", None, None)
    assert row.points == [[p[name] for name in COORDINATES] for p in ARM_ORDINARY]
    noise = np.array(row.noise)
    assert noise.shape == (5, 2) and np.all(np.abs(noise) < 5 * 0.1)
    # Ridge for each output row from SPEC section 6: U = Theta* Phi + eps, lambda = 1e-6.
    phi = np.array([[*point, 1.0] for point in row.points]).T  # 5 x N
    actions = THETA_A1 @ phi + noise.T
    expected = actions @ phi.T @ np.linalg.inv(phi @ phi.T + 1e-6 * np.eye(5))
    np.testing.assert_allclose(row.theta, expected, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(row.phi, phi)
    assert row.e_l2 == pytest.approx(np.linalg.norm(expected - THETA_A1), rel=1e-6)
    assert row.e_rmse > 0 and not row.diverged
    volume = math.sqrt(np.linalg.det(_phibar(ARM_ORDINARY).T @ _phibar(ARM_ORDINARY)))
    assert row.abs_det_phibar == pytest.approx(volume, rel=1e-9)


def test_the_target_group_gets_the_index_in_p3(
    arm_client: TestClient, db: sessionmaker[Session]
) -> None:
    participant = enrol_in_group(arm_client, db, "target")

    def check(points: list[dict[str, float]]) -> Any:
        return arm_client.post(
            "/api/participants/me/score", json={"points": points}, headers=participant.headers
        )

    assert check(ARM_ORDINARY).status_code == 409
    submit(arm_client, participant, 1, ARM_ORDINARY)
    submit(arm_client, participant, 2, ARM_ORDINARY)
    answer = check(ARM_ORDINARY)
    assert answer.status_code == 200, answer.text
    score = answer.json()["score"]
    phibar = _phibar(ARM_ORDINARY)
    det_g = np.linalg.det(phibar.T @ phibar)  # G = (s/N) Phibar Phibar^T with N = s = 5
    # score = 100 (det G / det G*)^(1/s), the D-efficiency, with G* of the machine teacher's
    # optimum (SPEC: sqrt(det G*) = |det Phibar*| about 0.1727), so det G* = det G / r^s.
    assert 0 < score < 100
    det_g_star = det_g / (score / 100) ** 5
    assert math.sqrt(det_g_star) == pytest.approx(OPTIMUM_VOLUME, abs=1e-4)
    with db() as session:
        [logged] = session.scalars(select(Event).where(Event.kind == "score_check")).all()
    assert logged.payload["score"] == score
    assert logged.payload["points"] == [[p[name] for name in COORDINATES] for p in ARM_ORDINARY]


def test_the_trajectory_gives_every_coordinate_and_the_joint_angles(
    arm_client: TestClient,
) -> None:
    body = arm_client.get("/api/skills/A1/trajectory", params={"fps": 10}).json()
    assert set(body) == {"skill", "fps", "times", *COORDINATES, "q1", "q2"}
    assert len(body["times"]) == 101 and body["times"][-1] == pytest.approx(10.0)
    q1, q2 = np.array(body["q1"]), np.array(body["q2"])
    # Forward kinematics with l1 = l2 = 1 m: the joint angles draw the same end-effector.
    np.testing.assert_allclose(body["px"], np.cos(q1) + np.cos(q1 + q2), atol=1e-9)
    np.testing.assert_allclose(body["py"], np.sin(q1) + np.sin(q1 + q2), atol=1e-9)
    assert (body["px"][0], body["py"][0]) == pytest.approx((0.2, 0.3))
    # SPEC section 6: A1 ends near (0.78, 1.18), slower than 0.3 m/s throughout.
    assert (body["px"][-1], body["py"][-1]) == pytest.approx((0.78, 1.18), abs=0.01)
    assert np.max(np.hypot(body["pxd"], body["pyd"])) < 0.3
    assert arm_client.get("/api/skills/S1/trajectory").status_code == 404


def test_the_schema_states_the_arms_points(arm_client: TestClient) -> None:
    schemas = arm_client.get("/openapi.json").json()["components"]["schemas"]
    point = schemas["ViaPoint"]
    assert point["required"] == list(COORDINATES) and point["x-max-reach"] == 2.0
    bounds = {name: (p["minimum"], p["maximum"]) for name, p in point["properties"].items()}
    assert bounds == {"px": (0, 2), "py": (0, 2), "pxd": (-V, V), "pyd": (-V, V)}
    points = schemas["ScoreRequest"]["properties"]["points"]
    assert (points["minItems"], points["maxItems"]) == (5, 5)
    assert set(schemas["ArmTrajectory"]["properties"]) >= {*COORDINATES, "q1", "q2"}


@pytest.mark.every_backend
def test_a_finished_arm_participant_exports_verifies_and_shows(
    arm_client: TestClient, arm_app: FastAPI, db: sessionmaker[Session], engine: Engine
) -> None:
    """One participant through the six phases: the export holds what recomputes each
    submission, teachlab verify recomputes them (and catches an edit), the experimenter's
    pages show the arm."""
    participant = enrol_in_group(arm_client, db, "control")
    for phase in range(1, 7):
        submit(arm_client, participant, phase, ARM_ORDINARY)
    design = arm_app.state.design

    [row, *_] = list(
        csv.DictReader(io.StringIO("".join(iter_table(engine, "submissions", "csv", design))))
    )
    assert (row["robot"], row["skill"], row["theta_shape"]) == ("arm", "A1", "2x5")
    assert [float(row[f"{name}_3"]) for name in COORDINATES] == [
        ARM_ORDINARY[2][name] for name in COORDINATES
    ]
    assert {"noise_2_5", "theta_2_5", "phi_5_5", "phibar_5_5", "px_min", "pyd_max"} <= set(row)
    assert not {"q_1", "theta_k"} & set(row)
    # The export alone recomputes Theta~: ridge on its points and noise (SPEC section 6).
    phi = np.array([[float(row[f"phi_{r}_{i}"]) for i in range(1, 6)] for r in range(1, 6)])
    noise = np.array([[float(row[f"noise_{r}_{i}"]) for r in (1, 2)] for i in range(1, 6)])
    actions = THETA_A1 @ phi + noise.T
    theta = actions @ phi.T @ np.linalg.inv(phi @ phi.T + float(row["lam"]) * np.eye(5))
    exported = [[float(row[f"theta_{r}_{c}"]) for c in range(1, 6)] for r in (1, 2)]
    np.testing.assert_allclose(exported, theta, rtol=1e-6, atol=1e-8)
    codebook = codebook_markdown(design)
    assert "Robot: the arm" in codebook and "(arm)" in codebook
    assert "| A2 | [-3, 0, -1, 0, 3.6; 0, -3, 0, -1, 1.8]" in codebook

    report = verify_database(engine)
    assert (report.submissions, report.findings) == (6, ())
    with engine.begin() as connection:
        connection.execute(text("UPDATE submission SET e_l2 = e_l2 * 2 WHERE phase = 2"))
    [finding] = verify_database(engine).findings
    assert finding.table == "submission" and "e_l2" in finding.problem

    token = "test-admin-token-0123456789abcdef"
    detail = arm_client.get(
        f"/api/admin/participants/{participant.participant_id}",
        headers={"Authorization": f"Bearer {token}"},
    ).json()
    first = detail["submissions"][0]
    assert first["points"] == ARM_ORDINARY and np.shape(first["theta"]) == (2, 5)
    signed_in = arm_client.post(
        "/admin/login", data={"token": token}, headers=SAME_SITE, follow_redirects=False
    )
    assert signed_in.status_code == 303
    page = arm_client.get(f"/admin/participants/{participant.participant_id}").text
    assert "(1.20, 0.40) m, (0.50, -0.20) m/s" in page and "Θ̃ (rows)" in page
    # |det Phibar| of the arm spans decades: three significant digits, never 0.000.
    assert f'<td class="num">{first["abs_det_phibar"]:.3g}</td>' in page
    assert "the arm, velocities ±1.5 m/s" in arm_client.get("/admin").text
    analysis = arm_client.get("/admin/analysis")
    assert analysis.status_code == 200 and "P1 -&gt; P3 (A1)" in analysis.text


@pytest.mark.every_backend
def test_the_export_gives_the_raw_determinant_beside_the_index_and_verify_checks_both(
    arm_client: TestClient, arm_app: FastAPI, db: sessionmaker[Session], engine: Engine
) -> None:
    """SPEC section 6: the score is the D-efficiency 100 (det G / det G*)^(1/s), stored and
    exported beside the raw |det Phibar|; the codebook gives |det Phibar*|, so the score
    recomputes from the export, and teachlab verify recomputes both from the points."""
    participant = enrol_in_group(arm_client, db, "target")
    for phase in (1, 2, 3):
        submit(arm_client, participant, phase, ARM_ORDINARY)
    design = arm_app.state.design
    rows = list(
        csv.DictReader(io.StringIO("".join(iter_table(engine, "submissions", "csv", design))))
    )
    phibar = _phibar(ARM_ORDINARY)
    volume = math.sqrt(np.linalg.det(phibar.T @ phibar))
    match = re.search(
        r"100 \(abs_det_phibar / ([0-9.]+)\)\^\(2/5\)", codebook_markdown(design)
    )
    assert match is not None
    optimum = float(match.group(1))
    assert optimum == pytest.approx(OPTIMUM_VOLUME, abs=1e-4)
    for row in rows:
        assert float(row["abs_det_phibar"]) == pytest.approx(volume, rel=1e-9)
        assert float(row["score"]) == pytest.approx(100 * (volume / optimum) ** 0.4, rel=1e-5)
    # An ordinary set of moderate speeds: about 16 (the square root of the ratio gave 1.0).
    assert 10 < float(rows[2]["score"]) < 25

    assert verify_database(engine).findings == ()
    with engine.begin() as connection:
        connection.execute(
            text("UPDATE submission SET abs_det_phibar = abs_det_phibar * 1.01 WHERE phase = 2")
        )
        # The score as the square root of the determinant ratio gave it, before the revision.
        connection.execute(
            text("UPDATE submission SET score = :old WHERE phase = 3"),
            {"old": 100 * volume / optimum},
        )
    findings = verify_database(engine).findings
    assert [(f.table, f.problem.split()[0]) for f in findings] == [
        ("submission", "abs_det_phibar"),
        ("submission", "score"),
    ]


def test_the_optimum_is_searched_before_the_first_request(
    arm_app: FastAPI, caplog: pytest.LogCaptureFixture
) -> None:
    """The server searches the arm's optimum and loads its kernels at start, so the first
    participant's score check does not wait for them."""
    from app.teaching.quality import machine_teacher_optimum

    design = arm_app.state.design
    machine_teacher_optimum.cache_clear()
    with (
        caplog.at_level("INFO", logger="app.services.science_warmup"),
        TestClient(arm_app, base_url=BASE_URL),
    ):
        searched = machine_teacher_optimum.cache_info()
        machine_teacher_optimum("arm", design.via_domain, design.points_per_trial)
        assert searched.misses == 1
        assert machine_teacher_optimum.cache_info().hits == searched.hits + 1
    assert any("study science ready" in record.getMessage() for record in caplog.records)
