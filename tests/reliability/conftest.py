"""A small finished study to check, tamper with and back up."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker
from study_client import BEST, ORDINARY, Enrolled, enrol_in_group, submit

PHASES = 6


def finish_participant(client: TestClient, enrolled: Enrolled) -> None:
    """Six submissions, with the events the page sends; score checks where guided."""
    for phase in range(1, PHASES + 1):
        state = client.get("/api/participants/me", headers=enrolled.headers).json()
        for kind in ("trial_shown", "slider_move"):
            response = client.post(
                "/api/participants/me/events",
                json={"kind": kind, "phase": phase, "detail": None},
                headers=enrolled.headers,
            )
            assert response.status_code == 204, response.text
        if state["guided"]:
            response = client.post(
                "/api/participants/me/score", json={"points": BEST}, headers=enrolled.headers
            )
            assert response.status_code == 200, response.text
        submit(client, enrolled, phase, ORDINARY if phase % 2 else BEST)


@pytest.fixture
def finished_study(client: TestClient, db: sessionmaker[Session]) -> list[Enrolled]:
    """A target and a control participant who completed every phase (12 submissions)."""
    people = [enrol_in_group(client, db, group) for group in ("target", "control")]
    for enrolled in people:
        finish_participant(client, enrolled)
    return people
