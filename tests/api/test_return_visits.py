"""Return visits over the API: the wait, early, in the window, late (both rules), return links."""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from return_study import SetClock, write_study
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, app_on, enrol

from app.config import Settings
from app.models import AssignmentSlot, Event, Participant, ReturnVisit, Submission
from app.services.events import first_broken_event
from app.services.integrity import verify_database
from app.services.trials import draw_noise
from app.teaching import get_skill

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

ME = "/api/participants/me"


@pytest.fixture(params=["allowed"])
def late_rule(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def clock() -> SetClock:
    return SetClock()


@pytest.fixture
def web_app(
    settings: Settings, engine: Engine, tmp_path: Path, late_rule: str, clock: SetClock
) -> Iterator[FastAPI]:
    # "closed-link": the closed rule, with the recruiter's code for that outcome.
    rule, _, link = late_rule.partition("-")
    extra = '\n[completion]\nclosed = {code = "C2CLOSED"}\n' if link else ""
    study_file = write_study(tmp_path, rule, extra)
    study = settings.model_copy(update={"study_file": study_file})
    application = app_on(study, engine)
    application.state.clock = clock
    yield application
    application.state.engine.dispose()


def _state(client: TestClient, who: Enrolled) -> dict:
    response = client.get(ME, headers=who.headers)
    assert response.status_code == 200, response.text
    return response.json()


def _submit(client: TestClient, who: Enrolled, phase: int, expected: int = 201) -> dict:
    response = client.post(
        f"{ME}/demonstrations", json={"phase": phase, "points": ORDINARY}, headers=who.headers
    )
    assert response.status_code == expected, response.text
    return response.json()


def _through_session_one(client: TestClient, db: sessionmaker[Session]) -> Enrolled:
    who = enrol(client, db, external_id="prolific-0001")
    _submit(client, who, 1)
    return who


def test_a_finished_session_waits_for_the_next_with_its_window_and_return_link(
    client: TestClient, db: sessionmaker[Session], clock: SetClock
) -> None:
    who = enrol(client, db)
    first = _state(client, who)
    assert (first["session"], first["sessions_total"]) == (1, 2)
    finished_at = clock.now
    outcome = _submit(client, who, 1)
    assert outcome == {"next_phase": 2, "completed": False, "completion_code": None}

    state = _state(client, who)
    step = state["step"]
    assert (state["session"], state["completed"], state["phase"]) == (2, False, 2)
    assert step["kind"] == "wait" and step["session"] == 2
    opens, closes = (datetime.fromisoformat(step[key]) for key in ("opens_at", "closes_at"))
    assert (opens - finished_at).days == 7 and (closes - opens).days == 3
    assert opens.utcoffset().total_seconds() == 0  # the server keeps UTC
    assert step["return_path"].startswith("/return/")
    # A reload during the wait shows the same wait; trials of session 2 are refused.
    assert _state(client, who) == state
    refused = _submit(client, who, 2, expected=409)
    assert "session 2 opens at" in refused["detail"]
    draft = client.put(f"{ME}/draft", json={"phase": 2, "points": ORDINARY}, headers=who.headers)
    assert draft.status_code == 409


def test_coming_back_early_shows_the_date_and_in_the_window_goes_on(
    client: TestClient, db: sessionmaker[Session], clock: SetClock
) -> None:
    who = _through_session_one(client, db)
    clock.advance(days=6, hours=23)
    early = _state(client, who)["step"]
    assert early["kind"] == "wait"
    clock.advance(hours=2)
    state = _state(client, who)
    assert state["step"] == {"kind": "trial", "phase": 2, "skill": "S2", "guided": False}
    outcome = _submit(client, who, 2)
    assert outcome["completed"] is True and outcome["completion_code"]
    with db() as session:
        visit = session.scalars(select(ReturnVisit)).one()
        assert visit.late is False and visit.returned_at == clock.now
        assert visit.closed_at is None
        sessions = dict(session.execute(select(Submission.phase, Submission.session)).all())
        assert sessions == {1: 1, 2: 2}
        kinds = session.scalars(select(Event.kind).order_by(Event.id)).all()
        assert "session_finished" in kinds and "session_returned" in kinds
        assert first_broken_event(session) is None


def test_session_two_has_its_own_noise_stream_and_session_one_keeps_todays(
    client: TestClient, db: sessionmaker[Session], clock: SetClock, engine: Engine
) -> None:
    who = _through_session_one(client, db)
    clock.advance(days=8)
    _state(client, who)
    _submit(client, who, 2)
    with db() as session:
        rows = session.scalars(select(Submission).order_by(Submission.phase)).all()
        seed = session.scalars(select(Participant.noise_seed)).one()
        points = [(p["q"], p["qd"]) for p in ORDINARY]
        one_sitting = [
            draw_noise(seed, row.phase, get_skill(row.skill), points, row.sigma) for row in rows
        ]
        assert rows[0].noise == one_sitting[0]
        assert rows[1].noise == draw_noise(
            seed, 2, get_skill("S2"), points, rows[1].sigma, session=2
        )
        assert not np.allclose(rows[1].noise, one_sitting[1])
    assert verify_database(engine).findings == ()


@pytest.mark.parametrize("late_rule", ["allowed"], indirect=True)
def test_a_late_return_is_recorded_as_late_and_allowed(
    client: TestClient, db: sessionmaker[Session], clock: SetClock
) -> None:
    who = _through_session_one(client, db)
    clock.advance(days=11)
    state = _state(client, who)
    assert state["step"]["kind"] == "trial"
    _submit(client, who, 2)
    with db() as session:
        visit = session.scalars(select(ReturnVisit)).one()
        assert visit.late is True and visit.closed_at is None


@pytest.mark.parametrize("late_rule", ["closed"], indirect=True)
def test_a_late_return_to_a_closing_study_ends_with_the_closed_outcome(
    client: TestClient, db: sessionmaker[Session], clock: SetClock
) -> None:
    who = _through_session_one(client, db)
    clock.advance(days=10, minutes=1)
    state = _state(client, who)
    assert state["step"]["kind"] == "closed" and state["step"]["session"] == 2
    assert state["completed"] is False and state["completion_code"]
    assert _state(client, who) == state  # it stays closed
    assert "closed" in _submit(client, who, 2, expected=409)["detail"]
    with db() as session:
        visit = session.scalars(select(ReturnVisit)).one()
        assert visit.late is True and visit.closed_at == clock.now
    # The page says so (no [completion] closed link here), and the return link no longer signs in.
    page = client.get("/done", headers=who.headers)
    assert page.status_code == 200 and "Session 2 closed on" in page.text
    assert state["completion_code"] in page.text
    assert (
        client.get("/study", headers=who.headers, follow_redirects=False)
        .headers["location"]
        .endswith("/done")
    )
    assert client.post("/api/participants/return", json={"key": "prolific-0001"}).status_code == 404
    # The link's page says that the study is over for them, with their code, signing no one in.
    with TestClient(client.app, base_url=BASE_URL) as other_browser:
        over = other_browser.get("/return/prolific-0001", follow_redirects=False)
        assert over.status_code == 200 and "Session 2 closed on" in over.text
        assert state["completion_code"] in over.text
        assert not other_browser.cookies.get("teachlab_participant")


def test_the_return_link_and_the_recruiter_id_sign_in_from_another_browser(
    client: TestClient, db: sessionmaker[Session], clock: SetClock
) -> None:
    who = _through_session_one(client, db)
    path = _state(client, who)["step"]["return_path"]
    key = path.removeprefix("/return/")
    clock.advance(days=8)
    with TestClient(client.app, base_url=BASE_URL) as other_browser:
        page = other_browser.get(path, follow_redirects=False)
        assert page.status_code == 303
        assert other_browser.cookies.get("teachlab_participant")
        followed = other_browser.get(page.headers["location"])
        # Welcomed back before the session's first trial (which the welcome page links).
        assert followed.url.path == "/welcome"
        assert "This is session 2 of 2" in followed.text
    # The key gave a new token: the old one is gone.
    assert client.get(ME, headers=who.headers).status_code == 401
    by_id = client.post("/api/participants/return", json={"key": "prolific-0001"})
    assert by_id.status_code == 200, by_id.text
    again = client.post("/api/participants/return", json={"key": key})
    token = again.json()["token"]
    assert client.get(ME, headers={"Authorization": f"Bearer {token}"}).json()["session"] == 2
    for wrong in ("nobody", "x" * 40):
        refused = client.post("/api/participants/return", json={"key": wrong})
        assert refused.status_code == 404
    assert client.get("/return/nobody").status_code == 404


def test_a_browser_signed_out_by_a_return_link_elsewhere_cannot_enrol_again(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    who = _through_session_one(client, db)
    path = _state(client, who)["step"]["return_path"]
    with TestClient(client.app, base_url=BASE_URL) as other_browser:
        assert other_browser.get(path, follow_redirects=False).status_code == 303
    client.cookies.set("teachlab_participant", who.token)  # the first browser's cookie
    # Its study link says where the study went, instead of offering a consent.
    page = client.get("/")
    assert page.status_code == 409
    assert "The study continues in another browser" in page.text
    assert 'id="consent-form"' not in page.text
    consent = {"consent": True, "external_id": None}
    refused = client.post("/api/participants", json=consent)
    assert refused.status_code == 409 and "another browser" in refused.json()["detail"]
    # Nor does a browser that holds a participant start a second one.
    with TestClient(client.app, base_url=BASE_URL) as other_browser:
        other_browser.get(path)
        refused = other_browser.post("/api/participants", json=consent)
        assert refused.status_code == 409 and "already takes part" in refused.json()["detail"]
    with db() as session:
        assert session.scalars(select(Participant.id)).all() == [who.participant_id]


def test_a_participant_in_session_one_has_no_return_link(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    enrol(client, db, external_id="prolific-0002")
    refused = client.post("/api/participants/return", json={"key": "prolific-0002"})
    assert refused.status_code == 404


def test_the_calendar_file_holds_the_window_in_utc_and_the_return_link(
    client: TestClient, db: sessionmaker[Session], clock: SetClock
) -> None:
    who = _through_session_one(client, db)
    step = _state(client, who)["step"]
    response = client.get(f"{ME}/calendar.ics", headers=who.headers)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/calendar")
    assert "attachment" in response.headers["content-disposition"]
    text = response.text
    assert text.startswith("BEGIN:VCALENDAR\r\n") and text.endswith("END:VCALENDAR\r\n")
    unfolded = text.replace("\r\n ", "")
    opens = datetime.fromisoformat(step["opens_at"]).strftime("%Y%m%dT%H%M%SZ")
    closes = datetime.fromisoformat(step["closes_at"]).strftime("%Y%m%dT%H%M%SZ")
    assert f"\r\nDTSTART:{opens}\r\n" in unfolded and f"\r\nDTEND:{closes}\r\n" in unfolded
    assert f"URL:{BASE_URL}{step['return_path']}\r\n" in unfolded
    assert all(len(line.encode()) <= 75 for line in text.split("\r\n"))
    clock.advance(days=7, seconds=1)
    _state(client, who)
    assert client.get(f"{ME}/calendar.ics", headers=who.headers).status_code == 409


def test_the_dashboard_lists_who_is_due_overdue_and_back_with_a_csv_of_links(
    client: TestClient, db: sessionmaker[Session], clock: SetClock, settings: Settings
) -> None:
    assert settings.admin_token is not None
    bearer = {"Authorization": f"Bearer {settings.admin_token.get_secret_value()}"}
    overdue = _through_session_one(client, db)  # prolific-0001: its window is days 7 to 10
    clock.advance(days=5)
    back, due = enrol(client, db, external_id="prolific-0003"), enrol(client, db)
    _submit(client, back, 1)  # both: days 12 to 15
    _submit(client, due, 1)
    clock.advance(days=3)
    waiting = enrol(client, db)
    _submit(client, waiting, 1)  # days 15 to 18
    clock.advance(days=4)  # day 12
    _state(client, back)  # it comes back
    with db() as session:
        keys = {v.participant_id: v.return_key for v in session.scalars(select(ReturnVisit))}

    page = client.get("/admin", headers=bearer)
    assert page.status_code == 200
    expected = ((overdue, "overdue"), (back, "returned"), (due, "due"), (waiting, "waiting"))
    for who, status in expected:
        assert (
            f'<tr data-status="{status}"><td><a href="/admin/participants/{who.participant_id}"'
            in page.text
        )
    assert f"{BASE_URL}/return/{keys[waiting.participant_id]}" in page.text

    response = client.get("/api/admin/return-visits.csv", headers=bearer)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/csv")
    rows = [line.split(",") for line in response.text.strip().split("\n")]
    assert rows[0] == [
        "session", "status", "participant_id", "external_id", "group", "opens_at",
        "closes_at", "return_link",
    ]  # fmt: skip
    by_id = {int(row[2]): row for row in rows[1:]}
    assert set(by_id) == {who.participant_id for who in (overdue, due, waiting)}  # not `back`
    assert by_id[overdue.participant_id][1:4] == [
        "overdue",
        str(overdue.participant_id),
        "prolific-0001",
    ]
    assert by_id[waiting.participant_id][-1] == f"{BASE_URL}/return/{keys[waiting.participant_id]}"
    assert client.get("/api/admin/return-visits.csv").status_code == 401


def test_the_export_and_codebook_give_each_trial_its_session(
    client: TestClient, db: sessionmaker[Session], clock: SetClock, settings: Settings
) -> None:
    assert settings.admin_token is not None
    bearer = {"Authorization": f"Bearer {settings.admin_token.get_secret_value()}"}
    who = _through_session_one(client, db)
    clock.advance(days=7, minutes=1)
    _state(client, who)
    _submit(client, who, 2)
    table = client.get("/api/admin/export/submissions.json", headers=bearer).json()
    assert [(row["phase"], row["session"]) for row in table] == [(1, 1), (2, 2)]
    with zipfile.ZipFile(
        io.BytesIO(client.get("/api/admin/export.zip", headers=bearer).content)
    ) as archive:
        codebook = archive.read("codebook.md").decode()
    assert "session 2 from P2" in codebook and "session_returned (payload" in codebook


@pytest.mark.parametrize("late_rule", ["closed-link"], indirect=True)
def test_a_closed_return_is_sent_to_the_recruiters_closed_code(
    client: TestClient, db: sessionmaker[Session], clock: SetClock
) -> None:
    who = _through_session_one(client, db)
    clock.advance(days=12)
    state = _state(client, who)
    assert state["step"]["kind"] == "closed"
    closed_link = "https://app.prolific.com/submissions/complete?cc=C2CLOSED"
    assert state["completion_url"] == closed_link
    page = client.get("/done", headers=who.headers, follow_redirects=False)
    assert (page.status_code, page.headers["location"]) == (303, closed_link)


def _statuses(client: TestClient, bearer: dict[str, str]) -> tuple[dict, dict[int, str]]:
    """The dashboard's totals and the export's status of each participant."""
    totals = client.get("/api/admin/progress", headers=bearer).json()["totals"]
    table = client.get("/api/admin/export/participants.json", headers=bearer).json()
    return totals, {row["participant_id"]: row["status"] for row in table}


def _slot_holders(db: sessionmaker[Session]) -> set[int | None]:
    with db() as session:
        return set(session.scalars(select(AssignmentSlot.participant_id)))


def test_between_sessions_is_waiting_then_overdue_and_only_who_stops_inside_drops_out(
    client: TestClient, db: sessionmaker[Session], clock: SetClock, settings: Settings
) -> None:
    assert settings.admin_token is not None
    bearer = {"Authorization": f"Bearer {settings.admin_token.get_secret_value()}"}
    between = _through_session_one(client, db)  # its window: days 7 to 10
    stopped = enrol(client, db)  # never submits session 1
    clock.advance(days=1)
    newcomer = enrol(client, db)  # its arrival frees the slots of who dropped out
    totals, status = _statuses(client, bearer)
    assert totals == {
        "participants": 3, "completed": 0, "active": 1, "dropped_out": 1,
        "waiting": 1, "overdue": 0, "closed": 0,
    }  # fmt: skip
    assert status == {
        between.participant_id: "waiting",
        stopped.participant_id: "dropped_out",
        newcomer.participant_id: "active",
    }
    holders = _slot_holders(db)
    assert between.participant_id in holders and stopped.participant_id not in holders

    clock.advance(days=7)  # day 8: due, still waiting
    assert _statuses(client, bearer)[1][between.participant_id] == "waiting"
    clock.advance(days=3)  # day 11: past the window, and the study lets a late one go on
    enrol(client, db)
    totals, status = _statuses(client, bearer)
    assert (totals["overdue"], totals["waiting"], status[between.participant_id]) == (
        1,
        0,
        "overdue",
    )
    assert between.participant_id in _slot_holders(db)
    with zipfile.ZipFile(
        io.BytesIO(client.get("/api/admin/export.zip", headers=bearer).content)
    ) as archive:
        codebook = archive.read("codebook.md").decode()
    assert "waiting (finished a session, the next one not open yet or open now)" in codebook

    _state(client, between)  # back, late, in session 2; then it stops inside it
    clock.advance(days=1)
    enrol(client, db)
    assert _statuses(client, bearer)[1][between.participant_id] == "dropped_out"
    assert between.participant_id not in _slot_holders(db)
    page = client.get("/admin", headers=bearer).text
    assert 'data-total="waiting"' in page and "Waiting for a session" in page


@pytest.mark.parametrize("late_rule", ["closed"], indirect=True)
def test_past_the_window_of_a_closing_study_is_closed_and_keeps_its_slot(
    client: TestClient, db: sessionmaker[Session], clock: SetClock, settings: Settings
) -> None:
    assert settings.admin_token is not None
    bearer = {"Authorization": f"Bearer {settings.admin_token.get_secret_value()}"}
    who = _through_session_one(client, db)
    clock.advance(days=10, minutes=1)
    enrol(client, db)
    totals, status = _statuses(client, bearer)
    assert (totals["closed"], totals["dropped_out"], status[who.participant_id]) == (
        1,
        0,
        "closed",
    )
    assert who.participant_id in _slot_holders(db)
    _state(client, who)  # comes back and is closed: still closed
    assert _statuses(client, bearer)[1][who.participant_id] == "closed"
    detail = client.get(f"/api/admin/participants/{who.participant_id}", headers=bearer)
    assert detail.json()["participant"]["status"] == "closed"
