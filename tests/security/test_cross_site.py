"""Another site cannot make a participant's or the experimenter's browser change anything.

A browser sends the study's cookie with a request another site's page starts (a form
post, a fetch); it also says where the request came from (Origin, Sec-Fetch-Site), which
that page cannot forge. Such a request that would change state is refused with 403 and
stores nothing; the same request from the study's own pages, and a Bearer-token client,
are served.
"""

from __future__ import annotations

from collections.abc import Callable

import httpx
import pytest
from browsing import FOREIGN_ORIGIN, SAME_ORIGIN, admin_cookie, participant_cookie
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled

from app.config import Settings
from app.main import create_app
from app.models import Draft, Event, Participant, Submission

Request = Callable[[TestClient, dict[str, str]], httpx.Response]

STATE_CHANGES: dict[str, Request] = {
    "submit": lambda client, headers: client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 1, "points": ORDINARY},
        headers=headers,
    ),
    "draft": lambda client, headers: client.put(
        "/api/participants/me/draft", json={"phase": 1, "points": ORDINARY}, headers=headers
    ),
    "event": lambda client, headers: client.post(
        "/api/participants/me/events", json={"kind": "blur", "phase": 1}, headers=headers
    ),
    "enrol": lambda client, headers: client.post(
        "/api/participants", json={"external_id": None, "consent": True}, headers=headers
    ),
}

# What a browser sends when another site's page starts the request.
FOREIGN = [
    {"Origin": FOREIGN_ORIGIN},
    {"Origin": "null"},  # a sandboxed frame or a data: page
    {"Origin": "http://testserver.evil.example"},
    {"Origin": "https://testserver"},  # another scheme is another origin
    {"Sec-Fetch-Site": "cross-site"},
    {"Sec-Fetch-Site": "same-site"},  # a sibling subdomain is not this site either
]


def _stored(db: sessionmaker[Session]) -> tuple[int, ...]:
    with db() as session:
        return tuple(
            session.scalar(select(func.count()).select_from(table)) or 0
            for table in (Participant, Submission, Draft, Event)
        )


@pytest.mark.parametrize("action", sorted(STATE_CHANGES))
@pytest.mark.parametrize("where", FOREIGN, ids=lambda headers: "=".join(*headers.items()))
def test_a_state_change_from_another_site_with_the_cookie_is_403_and_stores_nothing(
    client: TestClient,
    participant: Enrolled,
    db: sessionmaker[Session],
    action: str,
    where: dict[str, str],
) -> None:
    before = _stored(db)
    response = STATE_CHANGES[action](client, {**participant_cookie(participant), **where})
    assert response.status_code == 403
    assert "cross-site request refused" in response.json()["detail"]
    assert BASE_URL in response.json()["detail"]  # says which origin would do
    assert _stored(db) == before


@pytest.mark.parametrize(
    "where",
    [SAME_ORIGIN, {"Sec-Fetch-Site": "same-origin"}, {}],
    ids=["Origin", "Sec-Fetch-Site", "non-browser client"],
)
def test_the_same_requests_from_the_studys_own_pages_are_served(
    client: TestClient, participant: Enrolled, where: dict[str, str]
) -> None:
    headers = {**participant_cookie(participant), **where}
    assert STATE_CHANGES["draft"](client, headers).status_code == 204
    assert STATE_CHANGES["event"](client, headers).status_code == 204
    assert STATE_CHANGES["submit"](client, headers).status_code == 201


def test_a_bearer_token_client_is_not_concerned(client: TestClient, participant: Enrolled) -> None:
    # No cookie: another site's page cannot read the token, so it cannot send this header.
    headers = {**participant.headers, "Origin": FOREIGN_ORIGIN}
    assert STATE_CHANGES["submit"](client, headers).status_code == 201
    assert STATE_CHANGES["enrol"](client, {"Origin": FOREIGN_ORIGIN}).status_code == 201


def test_reading_is_not_a_state_change(client: TestClient, participant: Enrolled) -> None:
    headers = {**participant_cookie(participant), "Origin": FOREIGN_ORIGIN}
    assert client.get("/api/participants/me", headers=headers).status_code == 200


def test_the_public_address_behind_a_proxy_is_this_site(
    web_app: FastAPI, participant: Enrolled, settings: Settings
) -> None:
    # Behind a proxy the browser's Origin is the public address, not the one uvicorn sees.
    behind_proxy = create_app(settings.model_copy(update={"public_url": "https://study.lab.org"}))
    behind_proxy.dependency_overrides = web_app.dependency_overrides  # the test's database
    try:
        with TestClient(behind_proxy, base_url=BASE_URL) as client:
            public = {**participant_cookie(participant), "Origin": "https://study.lab.org"}
            assert STATE_CHANGES["event"](client, public).status_code == 204
            parent = {**participant_cookie(participant), "Origin": "https://lab.org"}
            assert STATE_CHANGES["event"](client, parent).status_code == 403
    finally:
        behind_proxy.state.engine.dispose()


def test_the_experimenters_cookie_is_guarded_too(client: TestClient, settings: Settings) -> None:
    signed_in = admin_cookie(settings)
    refused = client.post(
        "/admin/logout", headers={**signed_in, "Origin": FOREIGN_ORIGIN}, follow_redirects=False
    )
    assert refused.status_code == 403
    assert "set-cookie" not in refused.headers  # still signed in
    served = client.post(
        "/admin/logout", headers={**signed_in, **SAME_ORIGIN}, follow_redirects=False
    )
    assert served.status_code == 303


def test_cookies_are_http_only_and_same_site(client: TestClient) -> None:
    answer = STATE_CHANGES["enrol"](client, SAME_ORIGIN)
    cookie = answer.headers["set-cookie"].lower()
    assert "httponly" in cookie
    assert "samesite=lax" in cookie or "samesite=strict" in cookie
