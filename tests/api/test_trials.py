"""The trial rules: the guided-only score, one submission per phase, the stored results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BEST, ORDINARY, Enrolled, spec_score, submit

from app.db import begin_reading, utcnow
from app.models import Event, Participant, Submission
from app.services.errors import Conflict
from app.services.participants import authenticate
from app.services.trials import score_points
from app.teaching import evaluate_demonstration, get_skill

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

PAPER_SKILLS = ["S1", "S2", "S1", "S2", "S1", "S2"]


def _score(client: TestClient, enrolled: Enrolled, points: list) -> object:
    return client.post(
        "/api/participants/me/score", json={"points": points}, headers=enrolled.headers
    )


def _submissions(db: sessionmaker[Session], participant_id: int) -> list[Submission]:
    with db() as session:
        return list(
            session.scalars(
                select(Submission)
                .where(Submission.participant_id == participant_id)
                .order_by(Submission.phase)
            )
        )


def _events(db: sessionmaker[Session], participant_id: int, kind: str) -> list[Event]:
    with db() as session:
        return list(
            session.scalars(
                select(Event)
                .where(Event.participant_id == participant_id, Event.kind == kind)
                .order_by(Event.id)
            )
        )


def test_the_target_group_gets_the_score_in_p3_only(
    client: TestClient, db: sessionmaker[Session], target_participant: Enrolled
) -> None:
    for phase in (1, 2):
        assert _score(client, target_participant, ORDINARY).status_code == 409
        submit(client, target_participant, phase, ORDINARY)
    state = client.get("/api/participants/me", headers=target_participant.headers).json()
    assert state["phase"] == 3 and state["guided"] is True

    scores = [
        _score(client, target_participant, points).json()["score"]
        for points in (ORDINARY, BEST, ORDINARY)
    ]

    assert scores[0] == pytest.approx(spec_score(ORDINARY), abs=1e-9)
    assert scores[1] == pytest.approx(100.0, abs=1e-9)
    assert scores[2] == scores[0]
    logged = _events(db, target_participant.participant_id, "score_check")
    assert [event.phase for event in logged] == [3, 3, 3]
    assert [event.payload["score"] for event in logged] == scores
    assert logged[1].payload["points"] == [[p["q"], p["qd"]] for p in BEST]

    submit(client, target_participant, 3, ORDINARY)
    response = _score(client, target_participant, ORDINARY)
    assert response.status_code == 409
    assert "not guided" in response.json()["detail"]


def test_the_control_group_never_gets_a_score_anywhere(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    bodies = []
    for phase in range(1, 7):
        state = client.get("/api/participants/me", headers=participant.headers).json()
        assert state["guided"] is False
        response = _score(client, participant, ORDINARY)
        assert response.status_code == 409
        assert "score" not in response.json()
        bodies += [state, response.json(), submit(client, participant, phase, ORDINARY)]

    assert all("score" not in body for body in bodies)
    with db() as session:
        payloads = [
            event.payload
            for event in session.scalars(
                select(Event).where(Event.participant_id == participant.participant_id)
            )
        ]
    assert all(payload is None or "score" not in payload for payload in payloads)
    assert _events(db, participant.participant_id, "score_check") == []


def test_six_phases_in_order_then_completion(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    for phase in range(1, 7):
        state = client.get("/api/participants/me", headers=participant.headers).json()
        assert (state["phase"], state["skill"], state["completed"]) == (
            phase,
            PAPER_SKILLS[phase - 1],
            False,
        )
        outcome = submit(client, participant, phase, ORDINARY)
        if phase < 6:
            assert outcome == {"next_phase": phase + 1, "completed": False, "completion_code": None}

    assert outcome["completed"] is True and outcome["next_phase"] is None
    code = outcome["completion_code"]
    assert isinstance(code, str) and len(code) >= 8
    state = client.get("/api/participants/me", headers=participant.headers).json()
    assert state["completed"] is True and state["completion_code"] == code
    with db() as session:
        row = session.get(Participant, participant.participant_id)
        assert row.completion_code == code and row.completed_at is not None
    assert [s.skill for s in _submissions(db, participant.participant_id)] == PAPER_SKILLS


def test_completion_codes_differ_between_participants(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    from study_client import enrol

    codes = set()
    for _ in range(3):
        enrolled = enrol(client, db)
        for phase in range(1, 7):
            outcome = submit(client, enrolled, phase, ORDINARY)
        codes.add(outcome["completion_code"])
    assert len(codes) == 3


def test_a_repeated_submission_returns_the_first_body_and_stores_nothing(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    first = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 1, "points": ORDINARY},
        headers=participant.headers,
    )
    repeat = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 1, "points": BEST},
        headers=participant.headers,
    )

    assert first.status_code == 201 and repeat.status_code == 200
    assert repeat.json() == first.json()
    stored = _submissions(db, participant.participant_id)
    assert len(stored) == 1 and stored[0].points == [[p["q"], p["qd"]] for p in ORDINARY]
    assert len(_events(db, participant.participant_id, "submission")) == 1


def test_a_repeat_of_the_last_phase_returns_the_completion_code_again(
    client: TestClient, participant: Enrolled
) -> None:
    for phase in range(1, 7):
        outcome = submit(client, participant, phase, ORDINARY)
    repeat = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 6, "points": ORDINARY},
        headers=participant.headers,
    )
    assert repeat.status_code == 200 and repeat.json() == outcome


def test_another_phase_is_409_and_stores_nothing(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    for phase in (2, 3, 6):
        response = client.post(
            "/api/participants/me/demonstrations",
            json={"phase": phase, "points": ORDINARY},
            headers=participant.headers,
        )
        assert response.status_code == 409
        assert "current phase" in response.json()["detail"]
    assert _submissions(db, participant.participant_id) == []


def test_a_completed_participant_can_do_nothing_more(
    client: TestClient, db: sessionmaker[Session], target_participant: Enrolled
) -> None:
    for phase in range(1, 7):
        submit(client, target_participant, phase, ORDINARY)
    headers = target_participant.headers

    later = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 7, "points": ORDINARY},
        headers=headers,
    )
    draft = client.put(
        "/api/participants/me/draft", json={"phase": 6, "points": ORDINARY}, headers=headers
    )

    # The study has no phase 7: the schema says so, and the answer is a 422 naming it.
    assert later.status_code == 422 and later.json()["errors"][0]["field"] == "phase"
    assert draft.status_code == 409 and "completed" in draft.json()["detail"]
    assert _score(client, target_participant, ORDINARY).status_code == 409
    assert len(_submissions(db, target_participant.participant_id)) == 6


def test_results_recompute_from_the_database_alone(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    points_by_phase = [
        ORDINARY,
        BEST,
        [{"q": 0.1, "qd": -4.9}, {"q": 3.0, "qd": 0.2}],
        ORDINARY,
        BEST,
        [{"q": -2.0, "qd": 1.0}, {"q": 2.0, "qd": 1.0}],
    ]
    for phase, points in enumerate(points_by_phase, start=1):
        submit(client, participant, phase, points)

    with db() as session:
        seed = session.get(Participant, participant.participant_id).noise_seed
    for row in _submissions(db, participant.participant_id):
        # The noise is the participant's own stream (SPEC section 4): N(0, sigma) draws.
        expected_noise = np.random.default_rng([seed, row.phase]).normal(0.0, row.sigma, 2)
        assert row.noise == expected_noise.tolist()
        # Phi is s x N with columns phi(x_i) = (sin q_i, qd_i) (SPEC section 1).
        (q1, qd1), (q2, qd2) = row.points
        np.testing.assert_allclose(row.phi, [[math.sin(q1), math.sin(q2)], [qd1, qd2]])
        assert row.score == pytest.approx(
            spec_score([{"q": q1, "qd": qd1}, {"q": q2, "qd": qd2}], row.v_max)
        )

        again = evaluate_demonstration(
            get_skill(row.skill), row.points, row.noise, v_max=row.v_max, lam=row.lam
        )
        assert again.phi == row.phi and again.phibar == row.phibar
        assert again.abs_det_phibar == row.abs_det_phibar and again.score == row.score
        assert again.theta == (row.theta_k, row.theta_d)
        assert again.e_rmse == row.e_rmse and again.e_l2 == row.e_l2
        assert again.diverged == row.diverged
        assert math.isfinite(row.e_rmse) and row.sigma == 0.1 and row.v_max == 5.0


def test_a_degenerate_demonstration_stores_finite_results(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    # Two nearly identical states: Phi is almost singular, so the noise decides theta~
    # and the learnt loop is far from the skill (possibly unstable); nothing may be NaN.
    submit(client, participant, 1, [{"q": 0.0, "qd": 0.01}, {"q": 0.0, "qd": 0.0}])
    row = _submissions(db, participant.participant_id)[0]
    assert row.abs_det_phibar == 0.0
    for value in (row.e_rmse, row.e_l2, row.theta_k, row.theta_d):
        assert math.isfinite(value)


def test_submission_timings_come_from_the_first_display_and_first_slider_move(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    for kind in ("trial_shown", "slider_move", "slider_move", "trial_shown"):
        response = client.post(
            "/api/participants/me/events",
            json={"kind": kind, "phase": 1},
            headers=participant.headers,
        )
        assert response.status_code == 204
    submit(client, participant, 1, ORDINARY)
    submit(client, participant, 2, ORDINARY)

    shown = _events(db, participant.participant_id, "trial_shown")[0].created_at
    moved = _events(db, participant.participant_id, "slider_move")[0].created_at
    first, second = _submissions(db, participant.participant_id)
    assert first.shown_at == shown and first.first_move_at == moved
    assert first.seconds_from_display == pytest.approx((first.submitted_at - shown).total_seconds())
    assert first.seconds_from_first_move == pytest.approx(
        (first.submitted_at - moved).total_seconds()
    )
    assert first.seconds_from_display >= first.seconds_from_first_move >= 0
    assert first.submitted_at.tzinfo is not None
    # Phase 2 was never shown nor touched: no timings rather than made-up ones.
    assert second.shown_at is None and second.seconds_from_display is None


def test_a_score_check_scored_before_another_tab_submitted_the_trial_is_refused(
    client: TestClient, web_app: FastAPI, db: sessionmaker[Session], target_participant: Enrolled
) -> None:
    """The score is computed in a reading transaction and logged in a writing one; a
    submission of the guided trial in between ends it, so the check is refused (409) and
    logged nowhere."""
    for phase in (1, 2):
        submit(client, target_participant, phase, ORDINARY)
    points = [(point["q"], point["qd"]) for point in BEST]
    with Session(web_app.state.engine, expire_on_commit=False) as session:
        begin_reading(session)
        read_in_phase_3 = authenticate(session, target_participant.token)
        submit(client, target_participant, 3, ORDINARY)  # the other tab
        with pytest.raises(Conflict, match="not available in phase 4"):
            score_points(session, read_in_phase_3, web_app.state.design, points, utcnow())
    assert _events(db, target_participant.participant_id, "score_check") == []
