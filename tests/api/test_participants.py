"""Enrolment, the participant token (cookie and Bearer) and the participant's state."""

from __future__ import annotations

import math
import secrets
import threading
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime, timedelta

import pytest
from fastapi.testclient import TestClient
from httpx import Response
from sqlalchemy import Engine, func, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import Enrolled, enrol

from app.db import create_db_engine, utcnow
from app.design import StudyDesign, default_design
from app.models import AssignmentSlot, Event, Participant
from app.services.participants import ENROLMENT_REPEAT_WINDOW, create_participant
from app.services.protocol import LAST_SEEN_RESOLUTION, last_seen_resolution

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend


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
        # Issue 13: what comes now; in the paper's study always the current trial.
        "step": {"kind": "trial", "phase": 1, "skill": "S1", "guided": False},
        # Issue 10: the study's robot, for pages and clients that teach any robot.
        "robot": "pendulum",
        "session": 1,
        "sessions_total": 1,
        # Issue 11: the trial of the phase, what it asks for and the feedback it gives.
        "trial": 1,
        "trials_total": 1,
        "demonstration": "states",
        "given_states": None,
        "action_bound": None,
        "feedback": [],
        "draft_actions": None,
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


def _consent(client: TestClient, **fields: object) -> Response:
    client.cookies.clear()  # each request as from a browser whose first answer was lost
    return client.post("/api/participants", json={"consent": True, **fields})


def test_a_repeated_consent_request_finds_its_participant_again(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    key = secrets.token_urlsafe(16)
    first = _consent(client, enrolment_key=key)
    again = _consent(client, enrolment_key=key)

    assert (first.status_code, again.status_code) == (201, 200)
    assert again.json()["token"] != first.json()["token"]
    assert f"teachlab_participant={again.json()['token']}" in again.headers["set-cookie"]
    assert _count(db, Participant) == 1 and _count(db, AssignmentSlot) == 1
    with db() as session:
        kinds = session.scalars(select(Event.kind).order_by(Event.id)).all()
    assert kinds == ["consent", "consent_repeated"]
    # The lost answer's token is void; the new one is the participant's.
    old = {"Authorization": f"Bearer {first.json()['token']}"}
    new = {"Authorization": f"Bearer {again.json()['token']}"}
    client.cookies.clear()
    assert client.get("/api/participants/me", headers=old).status_code == 401
    assert client.get("/api/participants/me", headers=new).status_code == 200
    # Another key is another consent: a second participant.
    assert _consent(client, enrolment_key=secrets.token_urlsafe(16)).status_code == 201
    assert _count(db, Participant) == 2


def test_a_recruiter_id_resumes_only_with_its_own_enrolment_key(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    key = secrets.token_urlsafe(16)
    assert _consent(client, external_id="pid-7", enrolment_key=key).status_code == 201
    assert _consent(client, external_id="pid-7", enrolment_key=key).status_code == 200
    for other in ({"enrolment_key": secrets.token_urlsafe(16)}, {}):
        refused = _consent(client, external_id="pid-7", **other)
        assert refused.status_code == 409 and "already started" in refused.json()["detail"]
    # The key belongs to pid-7's consent; it cannot start, or take over, anyone else.
    stolen = _consent(client, external_id="pid-8", enrolment_key=key)
    assert stolen.status_code == 409 and "another consent" in stolen.json()["detail"]
    assert _count(db, Participant) == 1


def test_a_consent_cannot_be_repeated_after_the_window(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    key = secrets.token_urlsafe(16)
    assert _consent(client, enrolment_key=key).status_code == 201
    with db() as session:
        participant = session.scalars(select(Participant)).one()
        participant.consented_at -= ENROLMENT_REPEAT_WINDOW + timedelta(seconds=1)
        session.commit()
    late = _consent(client, enrolment_key=key)
    assert late.status_code == 409 and "cannot be repeated" in late.json()["detail"]
    assert _count(db, Participant) == 1


@pytest.mark.parametrize("key", ["short", "x" * 129, "has spaces in it, 22 chars+", 12345])
def test_a_malformed_enrolment_key_is_422(client: TestClient, key: object) -> None:
    response = _consent(client, enrolment_key=key)
    assert response.status_code == 422 and response.json()["detail"].startswith("enrolment_key")


def test_two_copies_of_one_consent_at_once_make_one_participant(
    database_url: str, engine: Engine, db: sessionmaker[Session]
) -> None:
    key = secrets.token_urlsafe(16)
    start = threading.Barrier(2)

    def consent(_: int) -> bool:
        copy_engine = create_db_engine(database_url)
        try:
            with Session(copy_engine, expire_on_commit=False) as session:
                start.wait()
                return create_participant(
                    session,
                    default_design(),
                    assignment_seed=0,
                    external_id="pid-twice",
                    enrolment_key=key,
                    recruiter_params={},
                    now=utcnow(),
                ).created
        finally:
            copy_engine.dispose()

    with ThreadPoolExecutor(max_workers=2) as pool:
        created = sorted(pool.map(consent, range(2)))

    assert created == [False, True]
    assert _count(db, Participant) == 1 and _count(db, AssignmentSlot) == 1
