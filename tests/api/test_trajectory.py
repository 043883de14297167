"""The target behaviour for playback: the 10 kHz rollout, downsampled."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fastapi.testclient import TestClient

G = 9.81


@pytest.mark.parametrize("fps", [1, 30, 60, 240])
def test_frames_cover_three_seconds_at_the_asked_rate(client: TestClient, fps: int) -> None:
    body = client.get(f"/api/skills/S1/trajectory?fps={fps}").json()
    assert body["skill"] == "S1" and body["fps"] == fps
    times = np.array(body["times"])
    assert len(times) == 3 * fps + 1 == len(body["q"]) == len(body["qd"])
    np.testing.assert_allclose(np.diff(times), 1 / fps, atol=1e-4)  # within one 10 kHz step
    assert (body["q"][0], body["qd"][0]) == (math.pi / 2, 0.0)


def test_s1_is_the_free_pendulum_and_conserves_energy(client: TestClient) -> None:
    body = client.get("/api/skills/S1/trajectory").json()
    q, qd = np.array(body["q"]), np.array(body["qd"])
    energy = qd**2 / 2 - G * np.cos(q)
    np.testing.assert_allclose(energy, energy[0], atol=1e-8)
    assert qd.max() == pytest.approx(math.sqrt(2 * G), rel=1e-3)  # speed at the bottom


def test_s2_falls_to_rest_without_crossing_zero(client: TestClient) -> None:
    body = client.get("/api/skills/S2/trajectory?fps=120").json()
    q = np.array(body["q"])
    assert q.min() >= 0 and q[-1] < 0.05


def test_the_default_rate_is_60(client: TestClient) -> None:
    assert client.get("/api/skills/S2/trajectory").json()["fps"] == 60


def test_an_unknown_skill_is_404(client: TestClient) -> None:
    response = client.get("/api/skills/S7/trajectory")
    assert response.status_code == 404 and "S7" in response.json()["detail"]


@pytest.mark.parametrize("fps", ["0", "241", "-5", "sixty", "2.5"])
def test_a_bad_rate_is_422_naming_fps(client: TestClient, fps: str) -> None:
    response = client.get(f"/api/skills/S1/trajectory?fps={fps}")
    assert response.status_code == 422 and response.json()["detail"].startswith("fps")


def test_browsers_may_keep_the_playback_and_a_repeat_is_the_same(client: TestClient) -> None:
    first = client.get("/api/skills/S1/trajectory?fps=30")
    again = client.get("/api/skills/S1/trajectory?fps=30")
    assert first.headers["content-type"] == "application/json"
    assert first.headers["cache-control"] == "public, max-age=3600"
    assert first.content == again.content
    assert client.get("/api/skills/S2/trajectory?fps=30").json()["skill"] == "S2"
