"""A phase of three trials over the API: the walk, resume, repeats, 409s, drafts, two tabs,
the noise of each trial and what `teachlab verify` and the export make of it."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BEST, ORDINARY, Enrolled, app_on, enrol_in_group

from app.analysis import parse_submissions_csv, plan_from_design
from app.analysis.records import records_by_participant
from app.config import Settings
from app.models import Event, Submission
from app.services.dashboard import progress, submission_records
from app.services.events import first_broken_event
from app.services.export import codebook_markdown, iter_table
from app.services.integrity import verify_database
from app.services.trials import draw_noise
from app.teaching import get_skill

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

TRIALS_STUDY = Path(__file__).resolve().parent.parent / "trials_study.toml"
ME = "/api/participants/me"
SUBMIT = "/api/participants/me/demonstrations"
DRAFT = "/api/participants/me/draft"
OTHER = [{"q": 0.4, "qd": 1.0}, {"q": -2.0, "qd": -3.0}]


@pytest.fixture
def web_app(settings: Settings, engine: Engine) -> Iterator[FastAPI]:
    application = app_on(settings.model_copy(update={"study_file": TRIALS_STUDY}), engine)
    yield application
    application.state.engine.dispose()


def _state(client: TestClient, who: Enrolled) -> dict:
    response = client.get(ME, headers=who.headers)
    assert response.status_code == 200, response.text
    return response.json()


def _post(client: TestClient, who: Enrolled, body: dict, path: str = SUBMIT):
    return client.post(path, json=body, headers=who.headers)


def test_a_participant_walks_the_trials_of_a_phase_and_resumes_in_each(
    client: TestClient, db: sessionmaker[Session], engine: Engine, settings: Settings
) -> None:
    target = enrol_in_group(client, db, "target")
    first = _state(client, target)
    assert (first["phase"], first["trial"], first["trials_total"], first["feedback"]) == (
        1,
        1,
        1,
        [],
    )
    assert _post(client, target, {"phase": 1, "points": ORDINARY}).status_code == 201

    block = _state(client, target)
    assert (block["phase"], block["trial"], block["trials_total"]) == (2, 1, 3)
    assert block["feedback"] == ["score", "replay"] and block["guided"] is True
    assert (block["demonstration"], block["given_states"], block["action_bound"]) == (
        "states",
        None,
        None,
    )
    # Several trials: the body must say which one.
    missing = _post(client, target, {"phase": 2, "points": ORDINARY})
    assert missing.status_code == 422
    assert missing.json()["detail"] == "trial: is required: phase 2 has 3 trials (1..3)"
    beyond = _post(client, target, {"phase": 2, "trial": 4, "points": ORDINARY})
    assert beyond.status_code == 422  # the schema bounds it by the study's longest phase
    assert _post(client, target, {"phase": 2, "trial": 2, "points": ORDINARY}).status_code == 409
    scored = _post(client, target, {"trial": 1, "points": BEST}, "/api/participants/me/score")
    assert scored.status_code == 200
    stale = _post(client, target, {"trial": 2, "points": BEST}, "/api/participants/me/score")
    assert stale.status_code == 409

    # A draft per trial: saved in trial 1, gone in trial 2, a draft of trial 2 kept there.
    assert (
        client.put(
            DRAFT, json={"phase": 2, "trial": 1, "points": OTHER}, headers=target.headers
        ).status_code
        == 204
    )
    assert (
        client.put(
            DRAFT, json={"phase": 2, "trial": 2, "points": OTHER}, headers=target.headers
        ).status_code
        == 409
    )
    assert _state(client, target)["draft"] == OTHER
    outcome = _post(client, target, {"phase": 2, "trial": 1, "points": ORDINARY})
    assert outcome.status_code == 201
    assert outcome.json() == {"next_phase": 2, "completed": False, "completion_code": None}
    second = _state(client, target)
    assert (second["phase"], second["trial"], second["draft"]) == (2, 2, None)

    # A repeat of trial 1 (its answer lost) is 200 with the first answer; nothing changes.
    repeat = _post(client, target, {"phase": 2, "trial": 1, "points": BEST})
    assert repeat.status_code == 200 and repeat.json() == outcome.json()
    assert (
        client.put(
            DRAFT, json={"phase": 2, "trial": 1, "points": OTHER}, headers=target.headers
        ).status_code
        == 409
    )
    assert (
        client.put(
            DRAFT, json={"phase": 2, "trial": 2, "points": BEST}, headers=target.headers
        ).status_code
        == 204
    )

    # Reload after a server restart: trial 2 with its draft.
    restarted = app_on(settings.model_copy(update={"study_file": TRIALS_STUDY}), engine)
    with TestClient(restarted) as browser:
        resumed = _state(browser, target)
        # Two tabs: both submit trial 2; one stores it, the other gets its answer.
        tab_a = _post(browser, target, {"phase": 2, "trial": 2, "points": BEST})
        tab_b = _post(client, target, {"phase": 2, "trial": 2, "points": ORDINARY})
    restarted.state.engine.dispose()
    assert (resumed["phase"], resumed["trial"], resumed["draft"]) == (2, 2, BEST)
    assert (tab_a.status_code, tab_b.status_code) == (201, 200)
    assert tab_b.json() == tab_a.json()

    assert _post(client, target, {"phase": 2, "trial": 3, "points": OTHER}).status_code == 201
    last = _state(client, target)
    assert (last["phase"], last["trial"], last["trials_total"], last["feedback"]) == (3, 1, 1, [])
    done = _post(client, target, {"phase": 3, "points": ORDINARY}).json()
    assert done["completed"] is True

    with db() as session:
        rows = session.scalars(
            select(Submission)
            .where(Submission.participant_id == target.participant_id)
            .order_by(Submission.id)
        ).all()
        seed = rows[0].participant.noise_seed
        submitted = session.scalars(
            select(Event).where(
                Event.participant_id == target.participant_id, Event.kind == "submission"
            )
        ).all()
    assert [(row.phase, row.trial) for row in rows] == [(1, 1), (2, 1), (2, 2), (2, 3), (3, 1)]
    assert rows[2].points == [[p["q"], p["qd"]] for p in BEST]  # tab A's, the first stored
    # Trial 1 keeps the one-sitting stream; trials 2 and 3 draw streams of their own.
    s1 = get_skill("S1")
    for row in rows:
        points = np.asarray(row.points)
        expected = np.random.default_rng(
            [seed, row.phase] if row.trial == 1 else [seed, row.phase, 1, row.trial]
        ).normal(0.0, 0.1, size=len(points))
        assert np.allclose(row.noise, expected), (row.phase, row.trial)
    same_points = draw_noise(seed, 2, s1, ORDINARY_ARRAY, 0.1, trial=2)
    assert same_points != draw_noise(seed, 2, s1, ORDINARY_ARRAY, 0.1, trial=3)
    # The log names the trial where the phase has several, and nowhere else.
    assert [event.payload.get("trial") for event in submitted] == [None, 1, 2, 3, None]
    report = verify_database(engine)
    assert report.findings == () and report.submissions == 5
    with Session(engine) as session:
        assert first_broken_event(session) is None


ORDINARY_ARRAY = [[p["q"], p["qd"]] for p in ORDINARY]


def test_the_control_group_gets_no_score_in_the_block(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    control = enrol_in_group(client, db, "control")
    _post(client, control, {"phase": 1, "points": ORDINARY})
    state = _state(client, control)
    assert (state["trial"], state["feedback"], state["guided"]) == (1, ["replay"], False)
    refused = _post(client, control, {"trial": 1, "points": BEST}, "/api/participants/me/score")
    assert refused.status_code == 409


def test_the_schema_bounds_the_trial_by_the_study(client: TestClient) -> None:
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    for body in ("DemonstrationRequest", "DraftRequest", "ScoreRequest"):
        trial = schemas[body]["properties"]["trial"]
        integer = next(option for option in trial["anyOf"] if option["type"] == "integer")
        assert (integer["minimum"], integer["maximum"]) == (1, 3), body
        assert "trial" not in schemas[body].get("required", [])


def _walk(client: TestClient, who: Enrolled) -> None:
    """Submit every trial of the study, each trial's points its own."""
    pools = [ORDINARY, BEST, OTHER]
    for number, (phase, trial) in enumerate([(1, 1), (2, 1), (2, 2), (2, 3), (3, 1)]):
        body = {"phase": phase, "trial": trial, "points": pools[number % 3]}
        assert _post(client, who, body).status_code == 201


def test_the_export_and_the_analysis_have_each_trial(
    client: TestClient, db: sessionmaker[Session], engine: Engine
) -> None:
    design = client.app.state.design  # type: ignore[attr-defined]
    target = enrol_in_group(client, db, "target")
    _walk(client, target)
    # A display logged in trial 2 times trial 2 only (the server, not the page, names the
    # trial: the page's 9 is replaced).
    control = enrol_in_group(client, db, "control")
    _post(client, control, {"phase": 1, "points": ORDINARY})
    _post(client, control, {"phase": 2, "trial": 1, "points": ORDINARY})
    event = {"kind": "trial_shown", "phase": 2, "detail": {"trial": 9}}
    assert _post(client, control, event, "/api/participants/me/events").status_code == 204
    _post(client, control, {"phase": 2, "trial": 2, "points": ORDINARY})

    submissions = list(
        csv.DictReader(io.StringIO("".join(iter_table(engine, "submissions", "csv", design))))
    )
    columns = list(submissions[0])
    assert columns[columns.index("phase") + 1] == "trial"
    assert [
        (r["phase"], r["trial"])
        for r in submissions
        if r["participant_id"] == str(target.participant_id)
    ] == [("1", "1"), ("2", "1"), ("2", "2"), ("2", "3"), ("3", "1")]
    control_rows = [r for r in submissions if r["participant_id"] == str(control.participant_id)]
    assert [bool(r["seconds_from_display"]) for r in control_rows] == [False, False, True]
    participants = list(
        csv.DictReader(io.StringIO("".join(iter_table(engine, "participants", "csv", design))))
    )
    where = {r["participant_id"]: (r["current_phase"], r["current_trial"]) for r in participants}
    assert where[str(target.participant_id)] == ("3", "1")
    assert where[str(control.participant_id)] == ("2", "3")
    summary = list(
        csv.DictReader(io.StringIO("".join(iter_table(engine, "summary", "csv", design))))
    )
    assert {"p1_e_rmse", "p2_t1_e_rmse", "p2_t3_e_rmse", "p3_e_rmse"} <= set(summary[0])
    assert "p2_e_rmse" not in summary[0]
    by_id = {r["participant_id"]: r for r in summary}
    assert by_id[str(target.participant_id)]["phases_submitted"] == "3"
    assert by_id[str(control.participant_id)]["phases_submitted"] == "1"
    assert (
        "| 2 | S1 | 3 | states | target | target: score, replay; control: replay |"
        in codebook_markdown(design)
    )

    records = parse_submissions_csv(
        io.StringIO("".join(iter_table(engine, "submissions", "csv", design)))
    )
    keys = records_by_participant(records)[str(target.participant_id)]
    assert sorted(keys) == [(1, 1), (2, 1), (2, 2), (2, 3), (3, 1)]
    with db() as session:
        assert sorted(
            records_by_participant(submission_records(session))[str(target.participant_id)]
        ) == sorted(keys)
    with db() as session:
        block = progress(session, design).phases[1]
    # The target walked all three trials of phase 2, the control two: one phase submitted.
    assert (block.submitted["target"], block.submitted["control"]) == (1, 0)
    comparison = plan_from_design(design).comparisons[0]
    assert (comparison.later, comparison.later_trial) == (2, 3)


def test_the_experimenters_record_of_a_participant_names_each_trial(
    client: TestClient, db: sessionmaker[Session], settings: Settings
) -> None:
    target = enrol_in_group(client, db, "target")
    _walk(client, target)
    assert settings.admin_token is not None
    bearer = {"Authorization": f"Bearer {settings.admin_token.get_secret_value()}"}
    path = f"/participants/{target.participant_id}"
    submissions = client.get(f"/api/admin{path}", headers=bearer).json()["submissions"]
    assert [(s["phase"], s["trial"]) for s in submissions] == [
        (1, 1),
        (2, 1),
        (2, 2),
        (2, 3),
        (3, 1),
    ]
    page = client.get(f"/admin{path}", headers=bearer).text
    assert [f"P2, trial {trial}" in page for trial in (1, 2, 3)] == [True, True, True]


def test_the_trial_page_says_which_trial_and_moves_on(
    client: TestClient,
    db: sessionmaker[Session],
    settings: Settings,
    engine: Engine,
    tmp_path: Path,
) -> None:
    target = enrol_in_group(client, db, "target")
    client.cookies.set("teachlab_participant", target.token)
    first = client.get("/study")
    assert first.status_code == 200 and "Trial " not in first.text
    _post(client, target, {"phase": 1, "points": ORDINARY})
    block = client.get("/study").text
    assert "Trial 1 of 3" in block and 'data-trial="1"' in block
    assert "in this trial. After that the next trial of this phase starts." in block
    _post(client, target, {"phase": 2, "trial": 1, "points": ORDINARY})
    # Phase 2 gives the replay: it comes first, and going on from it leads to the next trial.
    assert client.get("/", follow_redirects=False).headers["location"].endswith("/replay")
    assert _post(client, target, {}, "/api/participants/me/trials/2/1/continue").status_code == 201
    # A reload after the submission shows the next trial, not the instructions again.
    assert client.get("/", follow_redirects=False).headers["location"].endswith("/study")
    second = client.get("/study").text
    assert "Trial 2 of 3" in second and 'data-trial="2"' in second
    _post(client, target, {"phase": 2, "trial": 2, "points": ORDINARY})
    assert _post(client, target, {}, "/api/participants/me/trials/2/2/continue").status_code == 201
    last = client.get("/study").text
    assert "Trial 3 of 3" in last and "in this phase. After that the next phase starts." in last

    study = tmp_path / "de.toml"
    study.write_text('language = "de"\n' + TRIALS_STUDY.read_text(encoding="utf-8"), "utf-8")
    in_german = app_on(settings.model_copy(update={"study_file": study}), engine)
    with TestClient(in_german, cookies={"teachlab_participant": target.token}) as browser:
        assert "Durchgang 3 von 3" in browser.get("/study").text
    in_german.state.engine.dispose()
