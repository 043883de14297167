"""Score checks and sign-in attempts are limited per client with a clear 429.

The allowances are settings; the tests set small ones so that the limit is reached in a
few requests, and check the defaults are generous enough for a participant who checks
the score again and again.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from browsing import SAME_ORIGIN
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, enrol_in_group, submit

from app.config import Settings
from app.main import create_app
from app.models import Event

SCORE_CHECKS = 5
SIGN_IN_ATTEMPTS = 3


@pytest.fixture
def settings(database_url: str) -> Settings:
    return Settings(
        database_url=database_url,
        admin_token="test-admin-token-0123456789abcdef",
        score_checks_per_minute=SCORE_CHECKS,
        sign_in_attempts_per_minute=SIGN_IN_ATTEMPTS,
    )


def _in_guided_trial(client: TestClient, db: sessionmaker[Session]) -> Enrolled:
    enrolled = enrol_in_group(client, db, "target")
    submit(client, enrolled, 1, ORDINARY)
    submit(client, enrolled, 2, ORDINARY)
    return enrolled


def _check(client: TestClient, enrolled: Enrolled) -> httpx.Response:
    return client.post(
        "/api/participants/me/score", json={"points": ORDINARY}, headers=enrolled.headers
    )


def _assert_limited(answer: httpx.Response, what: str, allowance: int) -> None:
    assert answer.status_code == 429
    assert answer.headers["content-type"] == "application/json"
    assert 1 <= int(answer.headers["retry-after"]) <= 60
    detail = answer.json()["detail"]
    assert f"too many {what}" in detail and f"at most {allowance} a minute" in detail
    assert f"try again in {answer.headers['retry-after']} s" in detail


def _score_checks_logged(db: sessionmaker[Session], participant_id: int) -> int:
    with db() as session:
        query = select(func.count()).where(
            Event.participant_id == participant_id, Event.kind == "score_check"
        )
        return session.scalar(query) or 0


def test_score_checks_beyond_the_allowance_are_429_and_not_logged(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    enrolled = _in_guided_trial(client, db)
    answers = [_check(client, enrolled) for _ in range(SCORE_CHECKS + 2)]
    assert [a.status_code for a in answers[:SCORE_CHECKS]] == [200] * SCORE_CHECKS
    for refused in answers[SCORE_CHECKS:]:
        _assert_limited(refused, "score checks", SCORE_CHECKS)
    assert _score_checks_logged(db, enrolled.participant_id) == SCORE_CHECKS


def test_each_participant_behind_one_address_has_their_own_allowance(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    first, second = _in_guided_trial(client, db), _in_guided_trial(client, db)
    for _ in range(SCORE_CHECKS):
        assert _check(client, first).status_code == 200
    assert _check(client, first).status_code == 429
    assert _check(client, second).status_code == 200


def test_a_limited_participant_can_still_submit(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    enrolled = _in_guided_trial(client, db)
    for _ in range(SCORE_CHECKS + 1):
        _check(client, enrolled)
    assert submit(client, enrolled, 3, ORDINARY)["next_phase"] == 4


def test_sign_in_attempts_beyond_the_allowance_are_429(client: TestClient) -> None:
    attempts = [
        client.post("/admin/login", data={"token": f"guess-{i}"}, headers=SAME_ORIGIN)
        for i in range(SIGN_IN_ATTEMPTS)
    ]
    assert [a.status_code for a in attempts] == [401] * SIGN_IN_ATTEMPTS
    # The printed link's way of signing in counts against the same allowance.
    _assert_limited(client.get("/admin/login?token=guess"), "sign-in attempts", SIGN_IN_ATTEMPTS)
    form = client.post("/admin/login", data={"token": "guess"}, headers=SAME_ORIGIN)
    _assert_limited(form, "sign-in attempts", SIGN_IN_ATTEMPTS)


@pytest.fixture
def default_client(database_url: str, web_app: FastAPI) -> Iterator[TestClient]:
    """A client of an app with the default allowances (and the test's database)."""
    application = create_app(Settings(database_url=database_url, admin_token="t" * 32))
    application.dependency_overrides = web_app.dependency_overrides
    with TestClient(application, base_url=BASE_URL) as client:
        yield client
    application.state.engine.dispose()


def test_the_default_allowance_outlasts_an_eager_participant(
    default_client: TestClient, db: sessionmaker[Session]
) -> None:
    enrolled = _in_guided_trial(default_client, db)
    # Ten checks a guided trial is what the load benchmark's bots do; six times that
    # within a minute is still served.
    answers = [_check(default_client, enrolled).status_code for _ in range(60)]
    assert answers == [200] * 60
