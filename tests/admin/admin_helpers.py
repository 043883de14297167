"""Via points and the score check, for the experimenter's tests (the rest is study_client)."""

from __future__ import annotations

from fastapi.testclient import TestClient
from study_client import Enrolled

# Both points on one feature ray: |det Phibar| = 0.
WORST = [{"q": 0.5, "qd": 1.0}, {"q": 0.5, "qd": 1.0}]


def check_score(client: TestClient, enrolled: Enrolled, points: list[dict[str, float]]) -> float:
    response = client.post(
        "/api/participants/me/score", json={"points": points}, headers=enrolled.headers
    )
    assert response.status_code == 200, response.text
    return response.json()["score"]
