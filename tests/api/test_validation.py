"""Bad input is a 4xx naming what is wrong, and nothing of it is stored."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, func, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, app_on

from app.config import Settings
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


# --- The schema states what the server accepts, for the study file in use -------------

VARIANT = (
    'skills = ["S1"]\npoints_per_trial = 3\nv_max = 4.0\n'
    '[[phases]]\nskill = "S1"\n[[phases]]\nskill = "S1"\nguided_groups = ["target"]\n'
)


@pytest.fixture
def variant_client(settings: Settings, engine: Engine, tmp_path: Path) -> Iterator[TestClient]:
    """The app of a study with 3 points, V = 4, two phases and the skill S1 only."""
    study_file = tmp_path / "variant.toml"
    study_file.write_text(VARIANT, encoding="utf-8")
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    with TestClient(application, base_url=BASE_URL) as variant:
        yield variant


def _component(client: TestClient, name: str) -> dict[str, Any]:
    return client.get("/openapi.json").json()["components"]["schemas"][name]


def test_the_schema_states_the_study_files_points_box_and_phases(
    client: TestClient, variant_client: TestClient
) -> None:
    for app_client, count, v_max, phases in ((client, 2, 5.0, 6), (variant_client, 3, 4.0, 2)):
        request = _component(app_client, "DemonstrationRequest")["properties"]
        assert (request["points"]["minItems"], request["points"]["maxItems"]) == (count, count)
        assert (request["phase"]["minimum"], request["phase"]["maximum"]) == (1, phases)
        point = _component(app_client, "ViaPoint")["properties"]
        assert (point["q"]["minimum"], point["q"]["maximum"]) == (-math.pi, math.pi)
        assert (point["qd"]["minimum"], point["qd"]["maximum"]) == (-v_max, v_max)
        event_phase = _component(app_client, "ClientEvent")["properties"]["phase"]["anyOf"][0]
        assert event_phase["maximum"] == phases
    consent = _component(client, "ParticipantCreate")["properties"]["consent"]
    assert consent["const"] is True
    skills = variant_client.get("/openapi.json").json()["paths"]["/api/skills/{name}/trajectory"]
    assert skills["get"]["parameters"][0]["schema"]["enum"] == ["S1"]


def test_the_variant_studys_bounds_are_the_servers(variant_client: TestClient) -> None:
    token = variant_client.post("/api/participants", json={"consent": True}).json()["token"]
    headers = {"Authorization": f"Bearer {token}"}
    three = [{"q": 1.0, "qd": 3.9}, {"q": -1.0, "qd": -4.0}, {"q": math.pi, "qd": 0.0}]

    def draft(body: dict[str, Any]) -> Any:
        return variant_client.put("/api/participants/me/draft", json=body, headers=headers)

    assert draft({"phase": 1, "points": three}).status_code == 204
    assert draft({"phase": 1.0, "points": three}).status_code == 204  # 1.0 is an integer
    refused = {
        "points[0].qd": {"phase": 1, "points": [{"q": 1.0, "qd": 4.5}, *three[1:]]},
        "points": {"phase": 1, "points": three[:2]},
        "phase": {"phase": 3, "points": three},
    }
    for field, body in refused.items():
        response = draft(body)
        assert response.status_code == 422, body
        assert response.json()["errors"][0]["field"] == field
    # S2 is a skill of the paper's study but not of this one.
    assert variant_client.get("/api/skills/S2/trajectory").status_code == 404
    assert variant_client.get("/api/skills/S1/trajectory?fps=10").status_code == 200


def test_consent_false_is_422_with_its_reason_once(client: TestClient) -> None:
    response = client.post("/api/participants", json={"consent": False})
    assert response.status_code == 422
    assert response.json()["detail"] == (
        "consent: consent must be given (true) to take part in the study"
    )
    assert len(response.json()["errors"]) == 1
