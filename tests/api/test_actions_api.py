"""Actions trials over the API (issue 11, SPEC section 7), for the pendulum and the arm: the
submission of actions, the optimal action revealed after a confirmed one, drafts, the 422s
and 409s, no leak of the optimal action where it is not given, the schema, and what
`teachlab verify` makes of it."""

from __future__ import annotations

import asyncio
import csv
import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine, func, select, text
from sqlalchemy.orm import Session, sessionmaker
from study_client import ORDINARY, Enrolled, app_on, enrol_in_group

from app.analysis import parse_submissions_csv
from app.bots.pilot import drive_bots
from app.bots.teachers import teacher_factory
from app.config import Settings
from app.design import StudyDesign, default_design, load_design
from app.models import Event, OptimalActionReveal, Participant, Submission
from app.services.export import codebook_markdown, table_columns
from app.services.integrity import verify_database
from app.teaching import get_skill, optimal_actions

TESTS = Path(__file__).resolve().parent.parent
PENDULUM_STUDY = TESTS / "actions_study.toml"
ARM_STUDY = TESTS / "arm_actions_study.toml"
ME = "/api/participants/me"
SUBMIT = "/api/participants/me/demonstrations"
REVEAL = "/api/participants/me/optimal-action"
DRAFT = "/api/participants/me/draft"
TORQUES = [1.5, -2.25, 3.0]  # at P2's three given states
GIVEN = [[0.5, -1.0], [-1.0, 2.0], [2.0, 0.0]]


@pytest.fixture
def web_app(
    settings: Settings, engine: Engine, request: pytest.FixtureRequest
) -> Iterator[FastAPI]:
    study = getattr(request, "param", PENDULUM_STUDY)
    application = app_on(settings.model_copy(update={"study_file": study}), engine)
    yield application
    application.state.engine.dispose()


def _post(client: TestClient, who: Enrolled, path: str, body: dict):
    return client.post(path, json=body, headers=who.headers)


def _to_actions_block(client: TestClient, db: sessionmaker[Session], group: str) -> Enrolled:
    who = enrol_in_group(client, db, group)
    assert _post(client, who, SUBMIT, {"phase": 1, "points": ORDINARY}).status_code == 201
    return who


def _optimal(skill: str, states: list[list[float]]) -> list[list[float]]:
    return optimal_actions(get_skill(skill), np.asarray(states)).tolist()


def test_the_target_group_confirms_each_action_sees_the_optimal_one_and_submits(
    client: TestClient, db: sessionmaker[Session], engine: Engine
) -> None:
    target = _to_actions_block(client, db, "target")
    state = client.get(ME, headers=target.headers).json()
    assert (state["phase"], state["trial"], state["demonstration"]) == (2, 1, "actions")
    assert state["given_states"] == [{"q": q, "qd": qd} for q, qd in GIVEN]
    assert (state["action_bound"], state["feedback"]) == (20.0, ["optimal_action", "replay"])

    refused = _post(client, target, SUBMIT, {"phase": 2, "trial": 1, "points": ORDINARY})
    assert refused.status_code == 422 and "asks for actions" in refused.json()["detail"]
    beyond = _post(client, target, SUBMIT, {"phase": 2, "trial": 1, "actions": [1.0, 25.0, 0.0]})
    assert beyond.status_code == 422
    assert beyond.json()["errors"][0]["field"] == "actions[1]"
    assert "exceeds u_max = 20 by 5" in beyond.json()["detail"]
    unconfirmed = _post(client, target, SUBMIT, {"phase": 2, "trial": 1, "actions": TORQUES})
    assert unconfirmed.status_code == 409 and "actions[0] is not confirmed" in unconfirmed.text

    # The draft keeps the actions set so far; a reload finds them.
    saved = client.put(
        DRAFT, json={"phase": 2, "trial": 1, "actions": [1.5, None]}, headers=target.headers
    )
    assert saved.status_code == 204, saved.text
    assert client.get(ME, headers=target.headers).json()["draft_actions"] == [1.5, None]

    optimal = _optimal("S1", GIVEN)
    for index, torque in enumerate(TORQUES):
        body = {"phase": 2, "trial": 1, "index": index, "action": torque}
        answer = _post(client, target, REVEAL, body)
        assert answer.status_code == 200, answer.text
        assert answer.json() == {"index": index, "action": torque, "optimal": optimal[index][0]}
    again = _post(client, target, REVEAL, {"phase": 2, "trial": 1, "index": 0, "action": 1.5})
    assert again.json() == {"index": 0, "action": 1.5, "optimal": optimal[0][0]}
    changed = _post(client, target, REVEAL, {"phase": 2, "trial": 1, "index": 0, "action": 9.0})
    assert changed.status_code == 409 and "cannot change" in changed.json()["detail"]

    other = _post(client, target, SUBMIT, {"phase": 2, "trial": 1, "actions": [1.5, -2.25, 2.0]})
    assert other.status_code == 409 and "actions[2] differs" in other.json()["detail"]
    first = _post(client, target, SUBMIT, {"phase": 2, "trial": 1, "actions": TORQUES})
    assert first.status_code == 201, first.text
    repeat = _post(client, target, SUBMIT, {"phase": 2, "trial": 1, "actions": TORQUES})
    assert (repeat.status_code, repeat.json()) == (200, first.json())
    late = _post(client, target, REVEAL, {"phase": 2, "trial": 1, "index": 0, "action": 1.5})
    assert late.json()["optimal"] == optimal[0][0]  # a lost answer, asked again
    assert (
        _post(client, target, SUBMIT, {"phase": 2, "trial": 3, "actions": TORQUES}).status_code
        == 409
    )
    not_yet = _post(client, target, REVEAL, {"phase": 2, "trial": 3, "index": 0, "action": 1.0})
    assert not_yet.status_code == 409 and "not your current trial" in not_yet.json()["detail"]

    with db() as session:
        row = session.scalars(select(Submission).where(Submission.phase == 2)).one()
        reveals = session.scalars(select(OptimalActionReveal)).all()
        shown = session.scalars(select(Event).where(Event.kind == "optimal_action_shown")).all()
    assert (row.demonstration, row.points, row.actions) == (
        "actions",
        GIVEN,
        [[t] for t in TORQUES],
    )
    assert np.allclose(row.optimal_actions, optimal) and row.action_bound == 20.0
    assert row.noise is None and row.score is None and row.action_error > 0
    assert [(r.trial, r.index, r.action) for r in reveals] == [
        (1, i, [t]) for i, t in enumerate(TORQUES)
    ]
    assert [e.payload["index"] for e in shown] == [0, 1, 2]
    assert all(e.created_at is not None for e in shown)
    assert verify_database(engine).findings == ()


def test_the_optimal_action_leaks_nowhere_it_is_not_given(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    control = _to_actions_block(client, db, "control")
    refused = _post(client, control, REVEAL, {"phase": 2, "trial": 1, "index": 0, "action": 1.0})
    assert refused.status_code == 409 and "not shown" in refused.json()["detail"]
    states_phase = _post(client, control, SUBMIT, {"phase": 1, "actions": TORQUES})
    assert states_phase.status_code == 422 and "not actions" in states_phase.json()["detail"]
    draft = client.put(
        DRAFT, json={"phase": 2, "trial": 1, "actions": TORQUES}, headers=control.headers
    )
    assert draft.status_code == 204
    answers = [client.get(ME, headers=control.headers).text]
    for trial in (1, 2, 3):
        answer = _post(client, control, SUBMIT, {"phase": 2, "trial": trial, "actions": TORQUES})
        assert answer.status_code == 201, answer.text
        answers.append(answer.text)
    answers.append(client.get(ME, headers=control.headers).text)
    with db() as session:
        events = session.scalars(
            select(Event).where(Event.participant_id == control.participant_id)
        )
        answers.extend(json.dumps(event.payload) for event in events)
        assert session.scalar(select(OptimalActionReveal)) is None
    for value in (a for row in _optimal("S1", GIVEN) for a in row):
        assert all(f"{value!r}"[:8] not in text for text in answers), value
    assert all("optimal" not in text for text in answers)

    # The export has the actions and the action error; the analysis reads them back.
    admin = {"Authorization": "Bearer test-admin-token-0123456789abcdef"}
    exported = client.get("/api/admin/export/submissions.csv", headers=admin)
    assert exported.status_code == 200, exported.text
    rows = list(csv.DictReader(io.StringIO(exported.text)))
    block = [row for row in rows if row["phase"] == "2"]
    assert [row["demonstration"] for row in rows] == ["states", "actions", "actions", "actions"]
    assert [float(block[0][f"u_{i}"]) for i in (1, 2, 3)] == TORQUES
    assert float(block[0]["optimal_u_1"]) == pytest.approx(_optimal("S1", GIVEN)[0][0])
    assert (block[0]["q_3"], block[0]["noise_1"], block[0]["score"]) == ("2.0", "", "")
    records = parse_submissions_csv(io.StringIO(exported.text), "submissions.csv")
    assert [r.action_error is None for r in records] == [True, False, False, False]
    codebook = codebook_markdown(client.app.state.design)  # type: ignore[attr-defined]
    assert "| action_error | number |" in codebook and "| optimal_u_3 | number |" in codebook


def test_the_submissions_export_says_which_feedback_each_trial_showed(
    client: TestClient, db: sessionmaker[Session], engine: Engine
) -> None:
    """`guided` is the score only; `feedback` gives every kind a trial showed: the target
    group's P2 the optimal action and the replay, the control group's the replay."""
    target = _to_actions_block(client, db, "target")
    for index, torque in enumerate(TORQUES):
        body = {"phase": 2, "trial": 1, "index": index, "action": torque}
        assert _post(client, target, REVEAL, body).status_code == 200
    control = _to_actions_block(client, db, "control")
    for who in (target, control):
        body = {"phase": 2, "trial": 1, "actions": TORQUES}
        assert _post(client, who, SUBMIT, body).status_code == 201

    admin = {"Authorization": "Bearer test-admin-token-0123456789abcdef"}

    def exported() -> list[tuple[str, str, str, str, Any]]:
        answer = client.get("/api/admin/export/submissions.csv", headers=admin)
        assert answer.status_code == 200, answer.text
        return [
            (row["group"], row["phase"], row["trial"], row["guided"], json.loads(row["feedback"]))
            for row in csv.DictReader(io.StringIO(answer.text))
        ]

    expected = [
        ("target", "1", "1", "false", []),
        ("target", "2", "1", "false", ["optimal_action", "replay"]),
        ("control", "1", "1", "false", []),
        ("control", "2", "1", "false", ["replay"]),
    ]
    assert exported() == expected
    rows = client.get("/api/admin/export/submissions.json", headers=admin).json()
    assert [row["feedback"] for row in rows] == [e[4] for e in expected]
    with db() as session:
        order = (Submission.participant_id, Submission.phase, Submission.trial)
        stored = session.scalars(select(Submission).order_by(*order)).all()
    assert [row.feedback for row in stored] == [e[4] for e in expected]
    codebook = codebook_markdown(client.app.state.design)  # type: ignore[attr-defined]
    assert "| feedback | JSON array |" in codebook and "optimal_action (the optimal" in codebook
    assert "feedback gives every kind the trial showed" in codebook

    # A submission stored before the column: the study file's feedback for its group.
    with engine.begin() as connection:
        connection.execute(text("UPDATE submission SET feedback = NULL"))
    assert exported() == expected
    assert verify_database(engine).findings == ()


def test_the_papers_submissions_have_no_feedback_column() -> None:
    """The paper's study gives only the score, which `guided` says: its export is as it was."""
    design = default_design()
    names = [column.name for column in table_columns("submissions", design)]
    assert "guided" in names and "feedback" not in names


@pytest.mark.parametrize("web_app", [ARM_STUDY], indirect=True)
def test_the_arm_takes_forces_and_refuses_one_beyond_f_max(
    client: TestClient, db: sessionmaker[Session], engine: Engine, settings: Settings
) -> None:
    design = load_design(ARM_STUDY)
    target = enrol_in_group(client, db, "target")
    points = [
        {"px": 0.6, "py": 0.6, "pxd": 0.0, "pyd": 0.0},
        {"px": 1.0, "py": 0.5, "pxd": 0.1, "pyd": 0.1},
        {"px": 0.4, "py": 1.1, "pxd": -0.1, "pyd": 0.0},
        {"px": 1.2, "py": 0.8, "pxd": 0.0, "pyd": -0.1},
        {"px": 0.8, "py": 1.2, "pxd": 0.2, "pyd": 0.0},
    ]
    assert _post(client, target, SUBMIT, {"phase": 1, "points": points}).status_code == 201
    forces = [{"fx": 1.0 + i, "fy": -0.5 * i} for i in range(5)]
    beyond = [*forces[:3], {"fx": 12.0, "fy": 12.0}, forces[4]]
    refused = _post(client, target, SUBMIT, {"phase": 2, "actions": beyond})
    assert refused.status_code == 422 and refused.json()["errors"][0]["field"] == "actions[3]"
    assert "exceeds F_max = 15 by 1.97" in refused.json()["detail"]
    names = design.coordinate_names
    given = [[state[name] for name in names] for state in design.phase(2).given_states or ()]
    optimal = _optimal("A1", given)
    for index, force in enumerate(forces):
        answer = _post(client, target, REVEAL, {"phase": 2, "index": index, "action": force})
        assert answer.status_code == 200, answer.text
        assert answer.json()["optimal"] == pytest.approx(
            dict(zip(("fx", "fy"), optimal[index], strict=True))
        )
    assert _post(client, target, SUBMIT, {"phase": 2, "actions": forces}).status_code == 201
    with db() as session:
        row = session.scalars(select(Submission).where(Submission.phase == 2)).one()
    assert row.actions == [[f["fx"], f["fy"]] for f in forces] and row.robot == "arm"
    # The experimenter's record gives the forces as the participant sent them.
    assert settings.admin_token is not None
    token = settings.admin_token.get_secret_value()
    record = client.get(
        f"/api/admin/participants/{target.participant_id}",
        headers={"Authorization": f"Bearer {token}"},
    ).json()
    assert record["submissions"][1]["actions"] == forces
    assert record["submissions"][1]["action_bound"] == 15.0

    # Bots over HTTP give the arm's forces too, the target group's confirming each.
    bots = asyncio.run(_drive_bots(client.app, design))  # type: ignore[arg-type]
    with db() as session:
        stored = session.scalars(select(Submission).where(Submission.phase == 2)).all()
        reveals = session.scalar(select(func.count()).select_from(OptimalActionReveal))
    assert len(bots) == 4 and len(stored) == 5 and all(s.action_error for s in stored)
    assert reveals == 5 * (1 + _bots_in(db, "target"))  # the first target's and the bots'
    assert verify_database(engine).findings == ()
    # The schema states the arm's actions exactly.
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    actions = schemas["DemonstrationRequest"]["properties"]["actions"]["anyOf"][0]
    assert (actions["minItems"], actions["maxItems"]) == (5, 5)
    force = actions["items"]
    assert force["required"] == ["fx", "fy"] and force["x-max-norm"] == 15.0
    assert force["properties"]["fx"] == {"type": "number", "minimum": -15.0, "maximum": 15.0}
    reveal = schemas["OptimalActionRequest"]["properties"]
    assert (reveal["index"]["minimum"], reveal["index"]["maximum"]) == (0, 4)


async def _drive_bots(app: FastAPI, design: StudyDesign) -> list[str]:
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://testserver") as http:
        ids, _ = await drive_bots(
            http, teacher_factory("novice"), 4, 7, "arm", concurrency=2, skills=design.skill
        )
    return ids


def _bots_in(db: sessionmaker[Session], group: str) -> int:
    with db() as session:
        bots = select(func.count()).where(
            Participant.external_id.startswith("arm-"), Participant.group == group
        )
        return session.scalar(bots) or 0


def test_the_pendulum_schema_bounds_each_torque(client: TestClient) -> None:
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    actions = schemas["DemonstrationRequest"]["properties"]["actions"]["anyOf"][0]
    assert (actions["minItems"], actions["maxItems"]) == (2, 3)  # P3 has 2 given states, P2 3
    assert (actions["items"]["minimum"], actions["items"]["maximum"]) == (-20.0, 20.0)
