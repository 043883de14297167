"""Numbers no id can be (zero, negative, beyond the id column) are refused, never a 500.

PostgreSQL cannot compare an INTEGER column with a number beyond 32 bits, and no driver
binds one beyond 64 bits; asking for such a participant must answer like asking for
anyone who does not exist.
"""

from __future__ import annotations

import pytest
from browsing import admin_cookie
from fastapi import FastAPI
from fastapi.testclient import TestClient
from study_client import BASE_URL

from app.config import Settings

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

HOSTILE = ["0", "-1", str(2**31), str(2**63), "9" * 40]


@pytest.fixture
def unshielded(web_app: FastAPI) -> TestClient:
    """A client that sees a server error as the 500 a browser would get."""
    return TestClient(web_app, base_url=BASE_URL, raise_server_exceptions=False)


@pytest.mark.parametrize("number", HOSTILE)
def test_the_admin_api_refuses_numbers_no_id_can_be(
    unshielded: TestClient, settings: Settings, number: str
) -> None:
    assert settings.admin_token is not None
    bearer = {"Authorization": f"Bearer {settings.admin_token.get_secret_value()}"}
    answer = unshielded.get(f"/api/admin/participants/{number}", headers=bearer)
    assert answer.status_code == 422
    assert "participant_id" in answer.json()["detail"]


@pytest.mark.parametrize("number", HOSTILE)
def test_the_admin_pages_refuse_numbers_no_id_can_be(
    unshielded: TestClient, settings: Settings, number: str
) -> None:
    signed_in = admin_cookie(settings)
    page = unshielded.get(f"/admin/participants/{number}", headers=signed_in)
    found = unshielded.get(
        "/admin/find", params={"q": number}, headers=signed_in, follow_redirects=False
    )
    assert page.status_code == 422
    assert found.status_code == 404
