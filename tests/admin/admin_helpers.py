"""Participants made through the real participant API, for the experimenter's tests."""

from __future__ import annotations

import math

from fastapi.testclient import TestClient

ADMIN_TOKEN = "admin-test-token-with-enough-entropy-0123456789"
BASE_URL = "http://testserver"

# Two points whose index is the box's maximum: (pi/2, V) and (-pi/2, V) give |det Phibar| = 1.
BEST_POINTS = [{"q": math.pi / 2, "qd": 5.0}, {"q": -math.pi / 2, "qd": 5.0}]
# Both points on one feature ray: |det Phibar| = 0.
WORST_POINTS = [{"q": 0.5, "qd": 1.0}, {"q": 0.5, "qd": 1.0}]


def enrol(client: TestClient, external_id: str | None = None) -> dict[str, str]:
    """Enrol a consenting participant; the Bearer header that acts as them."""
    # A fresh cookie jar per participant: the API also sets the token as a cookie.
    client.cookies.clear()
    response = client.post("/api/participants", json={"external_id": external_id, "consent": True})
    assert response.status_code == 201, response.text
    client.cookies.clear()
    return {"Authorization": f"Bearer {response.json()['token']}"}


def submit(client: TestClient, headers: dict[str, str], phase: int, points: list) -> dict:
    response = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": phase, "points": points},
        headers=headers,
    )
    assert response.status_code == 201, response.text
    return response.json()


def check_score(client: TestClient, headers: dict[str, str], points: list) -> float:
    response = client.post("/api/participants/me/score", json={"points": points}, headers=headers)
    assert response.status_code == 200, response.text
    return response.json()["score"]
