"""Bad input is a 4xx naming what is wrong, and nothing of it is stored."""

from __future__ import annotations

import json
import math

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import ORDINARY, Enrolled

from app.models import Draft, Event, Submission

GOOD = ORDINARY[0]

# (points, the field the message must name)
BAD_POINTS = [
    ([GOOD], "points"),
    ([GOOD, GOOD, GOOD], "points"),
    ([], "points"),
    ([GOOD, {"q": 3.2, "qd": 0.0}], "points[1].q"),
    ([{"q": -3.15, "qd": 0.0}, GOOD], "points[0].q"),
    ([GOOD, {"q": 0.0, "qd": 5.01}], "points[1].qd"),
    ([GOOD, {"q": 0.0, "qd": -7}], "points[1].qd"),
    ([GOOD, {"q": "1.0", "qd": 0.0}], "points[1].q"),
    ([GOOD, {"q": None, "qd": 0.0}], "points[1].q"),
    ([GOOD, {"q": 0.0}], "points[1].qd"),
    ([GOOD, {"q": 0.0, "qd": 0.0, "extra": 1}], "points[1].extra"),
    ([GOOD, [0.0, 0.0]], "points[1]"),
    ("two points", "points"),
]


def _stored(db: sessionmaker[Session]) -> tuple[int, int, int]:
    with db() as session:
        return tuple(
            session.scalar(select(func.count()).select_from(model)) or 0
            for model in (Submission, Draft, Event)
        )


@pytest.mark.parametrize(("points", "field"), BAD_POINTS)
@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("post", "/api/participants/me/demonstrations"),
        ("post", "/api/participants/me/score"),
        ("put", "/api/participants/me/draft"),
    ],
)
def test_bad_points_are_422_naming_the_field(
    client: TestClient,
    db: sessionmaker[Session],
    target_participant: Enrolled,
    method: str,
    path: str,
    points: object,
    field: str,
) -> None:
    before = _stored(db)
    body = {"points": points} if path.endswith("score") else {"phase": 1, "points": points}

    response = client.request(method, path, json=body, headers=target_participant.headers)

    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail.startswith(field) or f"; {field}" in detail, detail
    assert response.json()["errors"][0]["field"].startswith(field)
    assert _stored(db) == before


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_numbers_are_422(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled, literal: str
) -> None:
    before = _stored(db)
    raw = '{"phase": 1, "points": [{"q": 0.5, "qd": LITERAL}, {"q": 1.0, "qd": 1.0}]}'
    raw = raw.replace("LITERAL", literal)
    response = client.post(
        "/api/participants/me/demonstrations",
        content=raw,
        headers={**participant.headers, "content-type": "application/json"},
    )
    assert response.status_code == 422, response.text
    assert response.json()["detail"].startswith("points[0].qd")
    assert _stored(db) == before


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"points": ORDINARY}, "phase"),
        ({"phase": "1", "points": ORDINARY}, "phase"),
        ({"phase": 0, "points": ORDINARY}, "phase"),
        ({"phase": 1.5, "points": ORDINARY}, "phase"),
        ({"phase": 1}, "points"),
    ],
)
def test_a_bad_phase_or_missing_points_is_422(
    client: TestClient, participant: Enrolled, body: dict, field: str
) -> None:
    response = client.post(
        "/api/participants/me/demonstrations", json=body, headers=participant.headers
    )
    assert response.status_code == 422
    assert response.json()["detail"].startswith(field)


def test_a_body_that_is_not_json_is_422(client: TestClient, participant: Enrolled) -> None:
    response = client.post(
        "/api/participants/me/demonstrations",
        content=b"{not json",
        headers={**participant.headers, "content-type": "application/json"},
    )
    assert response.status_code == 422


@pytest.mark.parametrize(
    "body",
    [
        {"kind": "keylogger", "phase": 1},
        {"kind": "focus", "phase": 0},
        {"kind": "focus", "phase": 7},
        {"kind": "focus", "detail": "not an object"},
    ],
)
def test_bad_client_events_are_422(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled, body: dict
) -> None:
    before = _stored(db)
    response = client.post("/api/participants/me/events", json=body, headers=participant.headers)
    assert response.status_code == 422
    assert _stored(db) == before


def test_nan_inside_an_event_detail_is_422(client: TestClient, participant: Enrolled) -> None:
    raw = '{"kind": "blur", "phase": 1, "detail": {"x": NaN}}'
    response = client.post(
        "/api/participants/me/events",
        content=raw,
        headers={**participant.headers, "content-type": "application/json"},
    )
    assert response.status_code == 422 and "detail" in response.json()["detail"]


def test_an_oversized_body_is_413_and_stores_nothing(
    client: TestClient, db: sessionmaker[Session], participant: Enrolled
) -> None:
    limit = client.app.state.settings.max_body_bytes  # type: ignore[attr-defined]
    before = _stored(db)
    big = {"kind": "page_view", "phase": 1, "detail": {"padding": "x" * (limit + 1)}}

    declared = client.post("/api/participants/me/events", json=big, headers=participant.headers)

    def chunks():
        body = json.dumps(big).encode()
        for start in range(0, len(body), 4096):
            yield body[start : start + 4096]

    streamed = client.post(
        "/api/participants/me/events",
        content=chunks(),
        headers={**participant.headers, "content-type": "application/json"},
    )

    for response in (declared, streamed):
        assert response.status_code == 413
        assert str(limit) in response.json()["detail"]
    assert _stored(db) == before


def test_a_body_just_under_the_limit_is_accepted(client: TestClient, participant: Enrolled) -> None:
    limit = client.app.state.settings.max_body_bytes  # type: ignore[attr-defined]
    # Padded with JSON whitespace: an event's detail has a bound of its own, far below.
    event = json.dumps({"kind": "page_view", "phase": 1, "detail": {"padding": "x"}})
    body = event + " " * (limit - len(event))
    assert len(body) == limit
    response = client.post(
        "/api/participants/me/events",
        content=body,
        headers={**participant.headers, "content-type": "application/json"},
    )
    assert response.status_code == 204


def test_unknown_paths_and_methods_are_4xx(client: TestClient, participant: Enrolled) -> None:
    assert client.get("/api/nothing-here").status_code == 404
    assert client.delete("/api/participants/me", headers=participant.headers).status_code == 405


def test_the_box_edges_themselves_are_allowed(client: TestClient, participant: Enrolled) -> None:
    edges = [{"q": -math.pi, "qd": -5.0}, {"q": math.pi, "qd": 5.0}]
    response = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 1, "points": edges},
        headers=participant.headers,
    )
    assert response.status_code == 201
