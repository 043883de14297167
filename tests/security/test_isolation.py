"""A participant's token reaches that participant's own data and nothing else.

The participant API names no participant: every path is ``/api/participants/me...``, and
the token says who "me" is. So the tests check that acting with one token changes and
shows only that participant's rows, and that no token of a participant opens anything of
the experimenter's.
"""

from __future__ import annotations

import re

from browsing import participant_cookie
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BEST, ORDINARY, Enrolled, enrol, submit

from app.models import Draft, Event, Participant, Submission
from app.routes import admin
from app.services.participants import hash_token


def _rows_of(db: sessionmaker[Session], participant_id: int) -> dict[str, int]:
    with db() as session:
        return {
            "submissions": len(
                session.scalars(
                    select(Submission).where(Submission.participant_id == participant_id)
                ).all()
            ),
            "events": len(
                session.scalars(select(Event).where(Event.participant_id == participant_id)).all()
            ),
            "draft": int(session.get(Draft, participant_id) is not None),
            "phase": session.get(Participant, participant_id).current_phase,  # type: ignore[union-attr]
        }


def test_the_participant_api_addresses_nobody_but_the_token_holder(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    participant_paths = [path for path in paths if path.startswith("/api/participants")]
    assert participant_paths
    for path in participant_paths:
        assert path == "/api/participants" or path.startswith("/api/participants/me"), path
        # No id to put another's in: the only path parameters name one of the token holder's
        # own trials (its phase and trial number).
        parameters = set(re.findall(r"\{([^}]+)\}", path))
        assert parameters <= {"phase", "trial"}, path


def test_one_token_changes_only_its_own_rows(client: TestClient, db: sessionmaker[Session]) -> None:
    alice, bob = enrol(client, db), enrol(client, db)
    bob_before = _rows_of(db, bob.participant_id)

    client.put(
        "/api/participants/me/draft",
        json={"phase": 1, "points": BEST},
        headers=alice.headers,
    )
    client.post(
        "/api/participants/me/events", json={"kind": "focus", "phase": 1}, headers=alice.headers
    )
    submit(client, alice, 1, ORDINARY)

    assert _rows_of(db, bob.participant_id) == bob_before
    alice_rows = _rows_of(db, alice.participant_id)
    assert (alice_rows["submissions"], alice_rows["phase"]) == (1, 2)


def test_one_token_shows_only_its_own_state(client: TestClient, db: sessionmaker[Session]) -> None:
    alice, bob = enrol(client, db), enrol(client, db)
    client.put("/api/participants/me/draft", json={"phase": 1, "points": BEST}, headers=bob.headers)
    submit(client, alice, 1, ORDINARY)

    as_alice = client.get("/api/participants/me", headers=alice.headers).json()
    as_bob = client.get("/api/participants/me", headers=participant_cookie(bob)).json()
    assert (as_alice["phase"], as_alice["draft"]) == (2, None)
    assert (as_bob["phase"], as_bob["draft"]) == (1, BEST)
    assert "group" not in as_alice and "token" not in as_alice


def test_a_participant_cannot_submit_into_another_participants_phase(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    alice, bob = enrol(client, db), enrol(client, db)
    submit(client, bob, 1, ORDINARY)
    # Alice is in phase 1; phase 2 is Bob's current phase, not hers.
    refused = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 2, "points": ORDINARY},
        headers=alice.headers,
    )
    assert refused.status_code == 409
    assert _rows_of(db, bob.participant_id)["submissions"] == 1
    assert _rows_of(db, alice.participant_id)["submissions"] == 0


def test_what_a_copy_of_the_database_holds_is_not_a_token(
    client: TestClient, participant: Enrolled
) -> None:
    stored = {"Authorization": f"Bearer {hash_token(participant.token)}"}
    assert client.get("/api/participants/me", headers=stored).status_code == 401


def test_a_participant_token_opens_nothing_of_the_experimenter(
    client: TestClient, participant: Enrolled
) -> None:
    as_bearer, as_cookie = participant.headers, participant_cookie(participant)
    for route in admin.api.routes:
        path = re.sub(r"\{file_format\}", "csv", re.sub(r"\{[^}]+\}", "1", route.path))  # type: ignore[attr-defined]
        for method in route.methods:  # type: ignore[attr-defined]
            for headers in (as_bearer, as_cookie):
                answer = client.request(method, path, headers=headers)
                assert answer.status_code == 401, (method, path)
    for path in ("/admin", "/admin/analysis", f"/admin/participants/{participant.participant_id}"):
        answer = client.get(path, headers=as_cookie, follow_redirects=False)
        assert answer.status_code == 303 and answer.headers["location"].startswith("/admin/login")
