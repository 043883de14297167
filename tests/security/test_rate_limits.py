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
from app.routes.admin import prefers_html
from app.services.admin_auth import ADMIN_COOKIE

SCORE_CHECKS = 5
SIGN_IN_ATTEMPTS = 3
ADMIN_TOKEN = "test-admin-token-0123456789abcdef"
# What Chromium sends with a navigation or a form submission.
BROWSER_ACCEPT = (
    "text/html,application/xhtml+xml,application/xml;q=0.9,image/avif,image/webp,"
    "image/apng,*/*;q=0.8,application/signed-exchange;v=b3;q=0.7"
)
BROWSER = {**SAME_ORIGIN, "Accept": BROWSER_ACCEPT}


@pytest.fixture
def settings(database_url: str) -> Settings:
    return Settings(
        database_url=database_url,
        admin_token=ADMIN_TOKEN,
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


def _sign_in_form(client: TestClient, token: str, target: str = "/admin") -> httpx.Response:
    """The sign-in form posted by a browser."""
    return client.post(
        "/admin/login",
        data={"token": token, "next": target},
        headers=BROWSER,
        follow_redirects=False,
    )


def _assert_limited_page(answer: httpx.Response, target: str) -> None:
    """The sign-in form again, 429, saying how long to wait."""
    assert answer.status_code == 429
    assert answer.headers["content-type"].startswith("text/html")
    seconds = answer.headers["retry-after"]
    assert 1 <= int(seconds) <= 60
    assert answer.headers["cache-control"] == "no-store"
    assert "set-cookie" not in answer.headers
    text = answer.text
    assert "Too many sign-in attempts from this address" in text
    assert f"at most {SIGN_IN_ATTEMPTS} a minute" in text
    assert f"try again in {seconds} s" in text
    assert 'role="alert"' in text
    assert '<input id="token" name="token"' in text  # the form itself, to try again later
    assert f'name="next" value="{target}"' in text


def test_a_browser_beyond_the_allowance_sees_the_sign_in_form_with_the_wait(
    client: TestClient,
) -> None:
    attempts = [
        _sign_in_form(client, f"guess-{i}", "/admin/analysis") for i in range(SIGN_IN_ATTEMPTS)
    ]
    assert [a.status_code for a in attempts] == [401] * SIGN_IN_ATTEMPTS
    assert all("That token is not right." in a.text for a in attempts)
    _assert_limited_page(_sign_in_form(client, "guess", "/admin/analysis"), "/admin/analysis")
    # Even the right token waits: the limit is what stops guessing.
    _assert_limited_page(_sign_in_form(client, ADMIN_TOKEN), "/admin")
    link = client.get(
        "/admin/login?token=guess&next=/admin/find", headers=BROWSER, follow_redirects=False
    )
    _assert_limited_page(link, "/admin/find")


@pytest.mark.parametrize(
    "accept",
    ["application/json", "*/*", "text/html;q=0.5, application/json", ""],
    ids=["json", "any", "json preferred", "none"],
)
def test_an_api_client_beyond_the_allowance_keeps_the_json_429(
    client: TestClient, accept: str
) -> None:
    headers = {**SAME_ORIGIN, "Accept": accept}
    for i in range(SIGN_IN_ATTEMPTS):
        client.post("/admin/login", data={"token": f"guess-{i}"}, headers=headers)
    form = client.post("/admin/login", data={"token": "guess"}, headers=headers)
    _assert_limited(form, "sign-in attempts", SIGN_IN_ATTEMPTS)
    link = client.get("/admin/login?token=guess", headers=headers)
    _assert_limited(link, "sign-in attempts", SIGN_IN_ATTEMPTS)


def test_the_right_token_signs_in_while_under_the_allowance(client: TestClient) -> None:
    for i in range(SIGN_IN_ATTEMPTS - 1):
        assert _sign_in_form(client, f"guess-{i}").status_code == 401
    signed_in = _sign_in_form(client, ADMIN_TOKEN, "/admin/analysis")
    assert signed_in.status_code == 303
    assert signed_in.headers["location"] == "/admin/analysis"
    assert ADMIN_COOKIE in signed_in.headers["set-cookie"]


@pytest.mark.parametrize(
    ("accept", "page"),
    [
        (BROWSER_ACCEPT, True),
        ("text/html", True),
        ("application/xhtml+xml", True),
        ("TEXT/HTML; charset=utf-8", True),
        ("application/json, text/html", True),  # equal weights: the page
        ("application/json;q=0.9, text/html", True),
        ("text/html;q=0.5, application/json", False),
        ("text/html;q=0", False),
        ("text/html;q=oops", False),
        ("application/json", False),
        ("*/*", False),
        ("", False),
    ],
)
def test_which_clients_are_taken_for_a_browser(accept: str, page: bool) -> None:
    assert prefers_html(accept) is page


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
