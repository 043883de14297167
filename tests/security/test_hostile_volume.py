"""Hostile input at volume: enrolments, events and drafts are limited, event details bounded.

The tests set small allowances so that a limit is reached in a few requests, and check
that the defaults let an honest lab room and an eager participant through.
"""

from __future__ import annotations

import re
import secrets
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine, func, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, app_on, enrol
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware

from app.config import Settings
from app.models import Draft, Event, Participant
from app.rate_limit import ENROLMENT_REPEATS_PER_MINUTE

ENROLMENTS = 3
EVENTS = 5
DETAIL_BYTES = 512
REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def settings(database_url: str) -> Settings:
    return Settings(
        database_url=database_url,
        admin_token="test-admin-token-0123456789abcdef",
        enrolments_per_minute=ENROLMENTS,
        events_per_minute=EVENTS,
        max_event_detail_bytes=DETAIL_BYTES,
    )


def _assert_limited(answer: httpx.Response, what: str, allowance: int) -> None:
    assert answer.status_code == 429, answer.text
    assert answer.headers["content-type"] == "application/json"
    seconds = answer.headers["retry-after"]
    assert 1 <= int(seconds) <= 60
    assert answer.json()["detail"] == (
        f"too many {what}: at most {allowance} a minute; try again in {seconds} s"
    )


def _consent(client: TestClient, key: str | None = None, **extra: object) -> httpx.Response:
    answer = client.post("/api/participants", json={"consent": True, "enrolment_key": key, **extra})
    client.cookies.clear()
    return answer


def _participants(db: sessionmaker[Session]) -> int:
    with db() as session:
        return session.scalar(select(func.count()).select_from(Participant)) or 0


def _events(db: sessionmaker[Session], participant_id: int, kind: str) -> int:
    with db() as session:
        query = select(func.count()).where(
            Event.participant_id == participant_id, Event.kind == kind
        )
        return session.scalar(query) or 0


def _key() -> str:
    return secrets.token_urlsafe(16)


# --- enrolment ----------------------------------------------------------------------------


def test_enrolments_beyond_the_allowance_are_429_and_store_nobody(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    answers = [_consent(client, _key()) for _ in range(ENROLMENTS + 2)]
    assert [a.status_code for a in answers[:ENROLMENTS]] == [201] * ENROLMENTS
    for refused in answers[ENROLMENTS:]:
        _assert_limited(refused, "enrolments from this address", ENROLMENTS)
    assert _participants(db) == ENROLMENTS


def test_a_lost_answer_repeated_is_not_starved_by_the_room(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    mine = _key()
    first = _consent(client, mine)
    assert first.status_code == 201
    # The rest of the room uses up the address's allowance meanwhile.
    for _ in range(ENROLMENTS - 1):
        assert _consent(client, _key()).status_code == 201
    assert _consent(client, _key()).status_code == 429
    # The answer to the first request was lost: the browser sends it again, and gets the
    # participant it already has, not a 429 and not a second participant.
    again = _consent(client, mine)
    assert again.status_code == 200, again.text
    assert again.json()["token"] != first.json()["token"]
    assert _participants(db) == ENROLMENTS


def test_repeats_of_one_key_have_their_own_small_allowance(client: TestClient) -> None:
    key = _key()
    assert _consent(client, key).status_code == 201
    repeats = [_consent(client, key) for _ in range(ENROLMENT_REPEATS_PER_MINUTE + 1)]
    assert [a.status_code for a in repeats[:ENROLMENT_REPEATS_PER_MINUTE]] == [
        200
    ] * ENROLMENT_REPEATS_PER_MINUTE
    _assert_limited(repeats[-1], "repeats of this consent", ENROLMENT_REPEATS_PER_MINUTE)


def test_a_key_the_limit_refused_counts_as_a_new_enrolment(client: TestClient) -> None:
    for _ in range(ENROLMENTS):
        assert _consent(client, _key()).status_code == 201
    refused = _key()
    assert _consent(client, refused).status_code == 429
    # Nothing was made for it, so sending it again is a new enrolment, still over the limit.
    assert _consent(client, refused).status_code == 429


def test_each_address_behind_a_trusted_proxy_has_its_own_allowance(
    web_app: FastAPI, db: sessionmaker[Session]
) -> None:
    # What uvicorn does with --forwarded-allow-ips: the proxy's X-Forwarded-For becomes the
    # client address the limits count by.
    proxied = ProxyHeadersMiddleware(web_app, trusted_hosts=["10.0.0.1"])
    with TestClient(proxied, base_url=BASE_URL, client=("10.0.0.1", 40000)) as client:

        def from_address(address: str) -> int:
            answer = client.post(
                "/api/participants",
                json={"consent": True},
                headers={"X-Forwarded-For": address},
            )
            client.cookies.clear()
            return answer.status_code

        assert [from_address("192.0.2.7") for _ in range(ENROLMENTS + 1)] == [201] * (
            ENROLMENTS
        ) + [429]
        assert from_address("198.51.100.9") == 201


@pytest.fixture
def default_client(database_url: str, engine: Engine) -> Iterator[TestClient]:
    """A client of an app with the default allowances (and the test's database)."""
    application = app_on(Settings(database_url=database_url, admin_token="t" * 32), engine)
    with TestClient(application, base_url=BASE_URL) as client:
        yield client
    application.state.engine.dispose()


LAB_ROOM = 40


def test_the_default_allowance_takes_a_lab_room_at_once(default_client: TestClient) -> None:
    answers = [_consent(default_client, _key()).status_code for _ in range(LAB_ROOM)]
    assert answers == [201] * LAB_ROOM


# --- the recruiter's ids ------------------------------------------------------------------

PROLIFIC_STUDY = """
require_external_id = true
external_id_pattern = "^[0-9a-f]{24}$"
"""
PROLIFIC_ID = "5f8d0c2a9b1e4d3c2b1a0f9e"


@pytest.fixture
def prolific_client(database_url: str, engine: Engine, tmp_path: Path) -> Iterator[TestClient]:
    study = tmp_path / "prolific.toml"
    study.write_text(PROLIFIC_STUDY, encoding="utf-8")
    settings = Settings(database_url=database_url, admin_token="t" * 32, study_file=study)
    application = app_on(settings, engine)
    with TestClient(application, base_url=BASE_URL) as client:
        yield client
    application.state.engine.dispose()


@pytest.mark.parametrize(
    "external_id",
    [
        "5F8D0C2A9B1E4D3C2B1A0F9E",  # upper case is not Prolific's
        "5f8d0c2a9b1e4d3c2b1a0f9",  # 23 characters
        PROLIFIC_ID + "\n",  # a newline does not slip past the $
        '=HYPERLINK("http://attacker.example","x")',
        "{{%PROLIFIC_PID%}}",  # the placeholder, never filled in
    ],
)
def test_a_study_refuses_ids_not_of_its_recruiters_pattern(
    prolific_client: TestClient, db: sessionmaker[Session], external_id: str
) -> None:
    answer = _consent(prolific_client, external_id=external_id)
    assert answer.status_code == 422
    body = answer.json()
    assert body["errors"] == [{"field": "external_id", "message": body["errors"][0]["message"]}]
    message = body["detail"]
    assert message.startswith(f"external_id: {external_id!r} is not a participant id of this")
    assert "must match ^[0-9a-f]{24}$" in message
    assert _participants(db) == 0


def test_a_study_that_requires_an_id_refuses_a_participant_without_one(
    prolific_client: TestClient, db: sessionmaker[Session]
) -> None:
    answer = _consent(prolific_client)
    assert answer.status_code == 422
    assert answer.json()["detail"] == (
        "external_id: this study needs the recruiter's participant id; open the study from "
        "the link your recruiter gave you"
    )
    assert _participants(db) == 0


def test_a_study_takes_an_id_of_its_recruiters_pattern(
    prolific_client: TestClient, db: sessionmaker[Session]
) -> None:
    assert _consent(prolific_client, external_id=PROLIFIC_ID).status_code == 201
    with db() as session:
        assert session.scalars(select(Participant.external_id)).all() == [PROLIFIC_ID]


def test_the_paper_study_takes_any_id_or_none(client: TestClient) -> None:
    assert _consent(client, external_id="anything-at-all").status_code == 201
    assert _consent(client).status_code == 201


# --- events and drafts --------------------------------------------------------------------


def _event(client: TestClient, who: Enrolled, detail: object = None) -> httpx.Response:
    return client.post(
        "/api/participants/me/events",
        json={"kind": "focus", "phase": 1, "detail": detail},
        headers=who.headers,
    )


def _draft(client: TestClient, who: Enrolled) -> httpx.Response:
    return client.put(
        "/api/participants/me/draft", json={"phase": 1, "points": ORDINARY}, headers=who.headers
    )


def test_events_and_drafts_share_one_allowance_per_participant(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    who = enrol(client, db)
    sent = [_event(client, who), _draft(client, who), _event(client, who)]
    sent += [_draft(client, who), _event(client, who)]
    assert [a.status_code for a in sent] == [204] * EVENTS
    _assert_limited(_event(client, who), "events and saved drafts", EVENTS)
    _assert_limited(_draft(client, who), "events and saved drafts", EVENTS)
    assert _events(db, who.participant_id, "focus") == 3
    # Another participant behind the same address has their own allowance.
    other = enrol(client, db)
    assert _event(client, other).status_code == 204
    assert _draft(client, other).status_code == 204


def test_a_limited_participant_can_still_submit(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    who = enrol(client, db)
    for _ in range(EVENTS + 1):
        _event(client, who)
    answer = client.post(
        "/api/participants/me/demonstrations",
        json={"phase": 1, "points": ORDINARY},
        headers=who.headers,
    )
    assert answer.status_code == 201, answer.text


def test_an_oversized_event_detail_is_422_and_not_logged(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    who = enrol(client, db)
    # {"note":"xxx..."} is 11 bytes of JSON around the text.
    at_limit = {"note": "x" * (DETAIL_BYTES - 11)}
    assert _event(client, who, at_limit).status_code == 204
    beyond = {"note": "é" * (DETAIL_BYTES // 2)}  # two bytes each in UTF-8
    answer = _event(client, who, beyond)
    assert answer.status_code == 422
    assert answer.json()["detail"] == (
        f"detail: is {DETAIL_BYTES + 11} bytes as JSON; an event's detail may hold at most "
        f"{DETAIL_BYTES} bytes"
    )
    with db() as session:
        payloads = session.scalars(
            select(Event.payload).where(
                Event.participant_id == who.participant_id, Event.kind == "focus"
            )
        ).all()
    assert payloads == [at_limit]


def test_the_default_event_detail_limit_is_a_few_kilobytes(
    default_client: TestClient, db: sessionmaker[Session]
) -> None:
    who = enrol(default_client, db)
    assert _event(default_client, who, {"note": "x" * 3000}).status_code == 204
    assert _event(default_client, who, {"note": "x" * 20_000}).status_code == 422


def test_the_default_allowance_outlasts_the_trial_page(
    default_client: TestClient, db: sessionmaker[Session]
) -> None:
    """The trial page saves the sliders once a pause of DRAFT_DELAY_MS follows a move, and
    logs its page view, trial display and first slider move once: a participant moving a
    slider step by step without stopping for a minute sends 60 s / DRAFT_DELAY_MS drafts,
    which the default allowance takes twice over, with the page's events besides."""
    drafts_js = (REPO_ROOT / "static" / "js" / "drafts.js").read_text(encoding="utf-8")
    delay = re.search(r"const DRAFT_DELAY_MS = (\d+);", drafts_js)
    assert delay is not None, "drafts.js no longer says the trial pages' draft delay"
    drafts_a_minute = 60_000 // int(delay.group(1))
    allowance = Settings().events_per_minute
    assert allowance >= 2 * drafts_a_minute + 3
    who = enrol(default_client, db)
    answers = [_draft(default_client, who).status_code for _ in range(drafts_a_minute)]
    answers += [_event(default_client, who).status_code for _ in range(3)]
    assert answers == [204] * (drafts_a_minute + 3)
    with db() as session:
        assert session.get(Draft, who.participant_id) is not None
