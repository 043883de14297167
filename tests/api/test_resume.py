"""Resume: a reload, a second tab or a server restart finds the phase and the sliders."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session
from study_client import BEST, ORDINARY, Enrolled, app_on, submit

from app.config import Settings
from app.db import begin_reading, utcnow
from app.services.errors import Conflict
from app.services.participants import authenticate, save_draft

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend


def _put_draft(client: TestClient, enrolled: Enrolled, phase: int, points: list) -> int:
    return client.put(
        "/api/participants/me/draft",
        json={"phase": phase, "points": points},
        headers=enrolled.headers,
    ).status_code


def test_the_draft_is_given_back_until_the_phase_is_submitted(
    client: TestClient, participant: Enrolled
) -> None:
    assert _put_draft(client, participant, 1, ORDINARY) == 204
    assert _put_draft(client, participant, 1, BEST) == 204  # the latest values win
    state = client.get("/api/participants/me", headers=participant.headers).json()
    assert state["draft"] == BEST

    submit(client, participant, 1, BEST)
    state = client.get("/api/participants/me", headers=participant.headers).json()
    assert state["phase"] == 2 and state["draft"] is None


def test_a_draft_for_another_phase_is_409(client: TestClient, participant: Enrolled) -> None:
    assert _put_draft(client, participant, 2, ORDINARY) == 409
    submit(client, participant, 1, ORDINARY)
    assert _put_draft(client, participant, 1, ORDINARY) == 409
    assert client.get("/api/participants/me", headers=participant.headers).json()["draft"] is None


def test_a_restarted_server_resumes_from_the_cookie(
    client: TestClient, settings: Settings, engine: Engine
) -> None:
    client.post("/api/participants", json={"consent": True})
    token = client.cookies["teachlab_participant"]
    submit_body = {"phase": 1, "points": ORDINARY}
    assert client.post("/api/participants/me/demonstrations", json=submit_body).status_code == 201
    draft = [{"q": 0.25, "qd": -1.5}, {"q": -2.0, "qd": 3.0}]
    assert (
        client.put("/api/participants/me/draft", json={"phase": 2, "points": draft}).status_code
        == 204
    )

    restarted = app_on(settings, engine)
    with TestClient(restarted, cookies={"teachlab_participant": token}) as browser:
        state = browser.get("/api/participants/me").json()
        repeat = browser.post("/api/participants/me/demonstrations", json=submit_body)
    restarted.state.engine.dispose()

    assert state["phase"] == 2 and state["skill"] == "S2" and state["draft"] == draft
    assert repeat.status_code == 200  # phase 1 was kept across the restart


def test_a_second_tab_sees_the_same_phase_and_sliders(
    client: TestClient, participant: Enrolled, web_app
) -> None:
    _put_draft(client, participant, 1, BEST)
    with TestClient(web_app) as second_tab:
        state = second_tab.get("/api/participants/me", headers=participant.headers).json()
    assert state["phase"] == 1 and state["draft"] == BEST


def test_sliders_checked_before_another_tab_submitted_the_phase_are_not_saved(
    client: TestClient, web_app: FastAPI, participant: Enrolled
) -> None:
    """A draft is checked in a reading transaction and stored in a writing one; a
    submission that commits in between moves the phase on, so it is refused (409), not
    saved over the next phase's sliders."""
    design = web_app.state.design
    with Session(web_app.state.engine, expire_on_commit=False) as session:
        begin_reading(session)
        read_in_phase_1 = authenticate(session, participant.token)
        submit(client, participant, 1, ORDINARY)  # the other tab
        points = [(point["q"], point["qd"]) for point in BEST]
        with pytest.raises(Conflict, match="not your current phase"):
            save_draft(session, read_in_phase_1, design, phase=1, points=points, now=utcnow())
    state = client.get("/api/participants/me", headers=participant.headers).json()
    assert state["phase"] == 2 and state["draft"] is None
