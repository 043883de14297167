"""Enrolment, the participant token (cookie and Bearer) and the participant's state."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta

from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import Enrolled, enrol

from app.design import StudyDesign
from app.models import AssignmentSlot, Event, Participant
from app.services.protocol import LAST_SEEN_RESOLUTION, last_seen_resolution


def _count(db: sessionmaker[Session], model: type) -> int:
    with db() as session:
        return session.scalar(select(func.count()).select_from(model)) or 0


def test_enrolment_answers_the_contract_and_sets_a_safe_cookie(client: TestClient) -> None:
    response = client.post("/api/participants", json={"external_id": None, "consent": True})

    assert response.status_code == 201
    body = response.json()
    assert body["phase"] == 1 and body["phases_total"] == 6
    assert len(body["token"]) >= 43  # 32 random bytes, URL-safe base64
    cookie = response.headers["set-cookie"]
    assert cookie.startswith(f"teachlab_participant={body['token']};")
    attributes = {part.strip().split("=")[0].lower() for part in cookie.split(";")}
    assert {"httponly", "path", "samesite", "max-age"} <= attributes
    assert "samesite=lax" in cookie.lower() and "path=/" in cookie.lower()
    assert "secure" not in attributes  # plain http here; https requests get Secure


def test_cookie_is_secure_over_https(web_app) -> None:
    with TestClient(web_app, base_url="https://testserver") as secure_client:
        response = secure_client.post("/api/participants", json={"consent": True})
    assert response.status_code == 201
    assert "secure" in response.headers["set-cookie"].lower()


def test_only_the_hash_of_the_token_is_stored(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    enrolled = enrol(client, db, external_id="PID-1")
    with db() as session:
        row = session.get(Participant, enrolled.participant_id)
    assert row is not None
    stored = [str(getattr(row, column.key)) for column in Participant.__table__.columns]
    assert all(enrolled.token not in value for value in stored)
    assert row.token_hash != enrolled.token and len(row.token_hash) == 64


def test_the_cookie_alone_resumes_the_participant(client: TestClient) -> None:
    client.post("/api/participants", json={"consent": True})
    response = client.get("/api/participants/me")
    assert response.status_code == 200 and response.json()["phase"] == 1


def test_state_follows_the_paper_design_and_hides_the_group(
    client: TestClient, participant: Enrolled
) -> None:
    body = client.get("/api/participants/me", headers=participant.headers).json()
    assert body == {
        "phase": 1,
        "phases_total": 6,
        "skill": "S1",
        "guided": False,
        "completed": False,
        "points_per_trial": 2,
        "domain": {"q": [-math.pi, math.pi], "qd": [-5.0, 5.0]},
        "draft": None,
        "completion_code": None,
        "completion_url": None,
    }
    assert "group" not in str(body) and "control" not in str(body)


def test_missing_or_wrong_tokens_are_401(client: TestClient, participant: Enrolled) -> None:
    for headers in ({}, {"Authorization": "Bearer not-a-token"}, {"Authorization": "Bearer "}):
        response = client.get("/api/participants/me", headers=headers)
        assert response.status_code == 401, headers
        assert "token" in response.json()["detail"] or "signed in" in response.json()["detail"]
    client.cookies.set("teachlab_participant", "forged")
    assert client.get("/api/participants/me").status_code == 401
    for method, path in (
        ("post", "/api/participants/me/score"),
        ("post", "/api/participants/me/demonstrations"),
        ("put", "/api/participants/me/draft"),
        ("post", "/api/participants/me/events"),
    ):
        client.cookies.clear()
        body = {"phase": 1, "points": [{"q": 0, "qd": 0}] * 2, "kind": "focus"}
        if path.endswith("events"):
            body = {"kind": "focus"}
        elif path.endswith("score"):
            body = {"points": [{"q": 0, "qd": 0}] * 2}
        assert client.request(method, path, json=body).status_code == 401, path


def _last_seen(db: sessionmaker[Session], participant: Enrolled) -> datetime:
    with db() as session:
        return session.get(Participant, participant.participant_id).last_seen_at


def test_a_request_renews_a_stale_last_seen_and_a_fresh_one_is_left_alone(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    stale = datetime.now(UTC) - 2 * LAST_SEEN_RESOLUTION
    with db() as session:
        session.get(Participant, participant.participant_id).last_seen_at = stale
        session.commit()

    before = datetime.now(UTC)
    assert client.get("/api/participants/me", headers=participant.headers).status_code == 200
    renewed = _last_seen(db, participant)
    assert renewed.tzinfo is not None and renewed >= before

    # Within the resolution neither a read nor a write touches the participant's row.
    assert client.get("/api/participants/me", headers=participant.headers).status_code == 200
    event = {"kind": "focus", "phase": 1}
    response = client.post("/api/participants/me/events", json=event, headers=participant.headers)
    assert response.status_code == 204
    assert _last_seen(db, participant) == renewed


def test_last_seen_is_renewed_well_within_a_short_inactivity_timeout() -> None:
    quick = StudyDesign(inactivity_timeout_minutes=1.0)
    assert last_seen_resolution(quick) == timedelta(seconds=1)
    assert last_seen_resolution(StudyDesign()) == LAST_SEEN_RESOLUTION


def test_consent_must_be_true_and_nothing_is_stored_without_it(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    for body in ({"consent": False}, {}, {"consent": "yes"}, {"consent": 1}):
        response = client.post("/api/participants", json=body)
        assert response.status_code == 422, body
        assert "consent" in response.json()["detail"]
    assert _count(db, Participant) == 0
    assert _count(db, AssignmentSlot) == 0
    assert _count(db, Event) == 0


def test_a_recruiter_id_can_start_only_once(client: TestClient, db: sessionmaker[Session]) -> None:
    link = {
        "external_id": "5f1e-prolific",
        "consent": True,
        "recruiter_params": {"STUDY_ID": "s1", "SESSION_ID": "x"},
    }
    first = client.post("/api/participants", json=link)
    assert first.status_code == 201
    client.cookies.clear()

    again = client.post("/api/participants", json=link)

    assert again.status_code == 409
    assert "5f1e-prolific" in again.json()["detail"]
    assert "already started" in again.json()["detail"]
    assert _count(db, Participant) == 1
    with db() as session:
        row = session.scalars(select(Participant)).one()
    assert row.recruiter_params == {"STUDY_ID": "s1", "SESSION_ID": "x"}


def test_enrolment_is_logged_as_the_first_event(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    enrolled = enrol(client, db)
    with db() as session:
        events = session.scalars(select(Event)).all()
    assert [(event.kind, event.participant_id) for event in events] == [
        ("consent", enrolled.participant_id)
    ]
