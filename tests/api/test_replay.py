"""The replay feedback over the API (SPEC section 7, issue 11): the learnt movement of a
submitted trial, the replay as the participant's step until they go on, the time spent on
it, and no trace of it in a trial or for a group without it.

The studies are tests/replay_study.toml and its arm twin: phase 1 has two trials of which
the target group sees the replay; phase 2 one trial without feedback.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from return_study import SetClock
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import Enrolled, app_on, enrol_in_group, ordinary_points, page_scripts

from app.config import Settings
from app.models import Event, Submission
from app.teaching import get_skill

TESTS = Path(__file__).resolve().parent.parent
STUDIES = {"pendulum": TESTS / "replay_study.toml", "arm": TESTS / "replay_arm_study.toml"}
ME = "/api/participants/me"
SUBMIT = "/api/participants/me/demonstrations"


def learnt_path(phase: int, trial: int) -> str:
    return f"/api/participants/me/trials/{phase}/{trial}/learnt"


def continue_path(phase: int, trial: int) -> str:
    return f"/api/participants/me/trials/{phase}/{trial}/continue"


@pytest.fixture(params=["pendulum", "arm"])
def robot(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
def clock() -> SetClock:
    return SetClock()


@pytest.fixture
def web_app(settings: Settings, engine: Engine, robot: str, clock: SetClock) -> Iterator[FastAPI]:
    application = app_on(settings.model_copy(update={"study_file": STUDIES[robot]}), engine)
    application.state.clock = clock
    yield application
    application.state.engine.dispose()


def _state(client: TestClient, who: Enrolled) -> dict:
    response = client.get(ME, headers=who.headers)
    assert response.status_code == 200, response.text
    return response.json()


def _submit(client: TestClient, who: Enrolled, phase: int, trial: int | None) -> None:
    state = _state(client, who)
    points = ordinary_points(state["robot"], state["points_per_trial"])
    body: dict = {"phase": phase, "points": points}
    if trial is not None:
        body["trial"] = trial
    response = client.post(SUBMIT, json=body, headers=who.headers)
    assert response.status_code == 201, response.text


def test_the_learnt_movement_comes_after_the_submission_and_the_replay_waits_for_continue(
    client: TestClient, db: sessionmaker[Session], robot: str, clock: SetClock
) -> None:
    target = enrol_in_group(client, db, "target")
    first = _state(client, target)
    assert first["feedback"] == ["replay"] and first["step"]["kind"] == "trial"
    early = client.get(learnt_path(1, 1), headers=target.headers)
    assert early.status_code == 409
    assert early.json()["detail"] == (
        "trial 1 of phase 1 is not submitted yet: its replay comes after it"
    )
    assert client.post(continue_path(1, 1), headers=target.headers).status_code == 409

    _submit(client, target, 1, 1)
    # A reload finds the replay again: the server holds it as the step until they go on.
    for _ in range(2):
        state = _state(client, target)
        assert state["step"] == {"kind": "replay", "phase": 1, "trial": 1, "skill": state["skill"]}
        assert (state["phase"], state["trial"]) == (1, 2)

    skill = get_skill(state["skill"])
    answers = {
        fps: client.get(learnt_path(1, 1), params={"fps": fps}, headers=target.headers)
        for fps in (60, 24)
    }
    for fps, response in answers.items():
        assert response.status_code == 200, response.text
        assert response.headers["cache-control"] == "no-store"
        body = response.json()
        assert (body["phase"], body["trial"], body["skill"], body["fps"]) == (1, 1, skill.name, fps)
        trajectory = client.get(f"/api/skills/{skill.name}/trajectory", params={"fps": fps})
        # The target is the trajectory endpoint's answer; the learnt one has its fields,
        # on the same frames, from the skill's start.
        assert body["target"] == trajectory.json()
        assert body["learnt"].keys() == body["target"].keys()
        assert body["learnt"]["times"] == body["target"]["times"]
        assert len(body["learnt"]["times"]) == round(skill.duration * fps) + 1
        names = [name for name in body["target"] if name not in {"skill", "fps", "times"}]
        start = [body["learnt"][name][0] for name in names[: len(skill.x0)]]
        assert start == pytest.approx(list(skill.x0), abs=1e-9)
        # Learnt from noisy ordinary points: close to the target, not the target itself.
        assert body["learnt"][names[0]] != body["target"][names[0]]
    with db() as session:
        stored = session.scalars(select(Submission).where(Submission.trial == 1)).one()
    learnt = skill.robot_model.simulate(np.asarray(stored.theta), skill.x0, skill.duration)
    last = answers[60].json()["learnt"]
    assert [last[name][-1] for name in names[: len(skill.x0)]] == pytest.approx(
        learnt.states[-1].tolist(), abs=1e-9
    )
    assert answers[60].json()["diverged"] is stored.diverged is False
    # The phase chose no measure: the replay says nothing of how close it came.
    assert answers[60].json()["measure"] is None

    for fps in (0, 241):
        bad = client.get(learnt_path(1, 1), params={"fps": fps}, headers=target.headers)
        assert bad.status_code == 422
    for phase, trial in ((3, 1), (1, 3)):
        missing = client.get(learnt_path(phase, trial), headers=target.headers)
        assert missing.status_code == 404, missing.text
    assert client.get(learnt_path(0, 1), headers=target.headers).status_code == 422

    clock.advance(seconds=12.5)
    went_on = client.post(continue_path(1, 1), headers=target.headers)
    assert went_on.status_code == 201, went_on.text
    assert went_on.json()["feedback_seconds"] == pytest.approx(12.5)
    clock.advance(seconds=3)
    repeat = client.post(continue_path(1, 1), headers=target.headers)
    assert (repeat.status_code, repeat.json()) == (200, went_on.json())
    assert _state(client, target)["step"]["kind"] == "trial"
    # The replay stays viewable for its trial; going on is recorded once.
    assert client.get(learnt_path(1, 1), headers=target.headers).status_code == 200

    # Trial 2: the next trial's submission ends a replay nobody went on from; its time
    # stays empty, and going on from it afterwards is refused.
    _submit(client, target, 1, 2)
    assert _state(client, target)["step"] == {
        "kind": "replay",
        "phase": 1,
        "trial": 2,
        "skill": skill.name,
    }
    _submit(client, target, 2, None)
    done = _state(client, target)
    assert done["completed"] is True and done["step"] is None
    late = client.post(continue_path(1, 2), headers=target.headers)
    assert late.status_code == 409
    assert "a later trial was submitted" in late.json()["detail"]
    no_replay = client.get(learnt_path(2, 1), headers=target.headers)
    assert no_replay.status_code == 409
    assert no_replay.json()["detail"] == "there is no replay in trial 1 of phase 2 for your group"

    with db() as session:
        rows = session.scalars(select(Submission).order_by(Submission.phase, Submission.trial))
        timings = [(row.phase, row.trial, row.feedback_seconds) for row in rows]
        events = session.scalars(select(Event).where(Event.kind == "replay_continued")).all()
    assert timings == [(1, 1, pytest.approx(12.5)), (1, 2, None), (2, 1, None)]
    assert [event.payload for event in events] == [
        {"trial": 1, "feedback_seconds": pytest.approx(12.5)}
    ]

    export = client.get(
        "/api/admin/export/submissions.csv",
        headers={"Authorization": "Bearer test-admin-token-0123456789abcdef"},
    )
    rows = list(csv.DictReader(io.StringIO(export.text)))
    assert [(row["trial"], row["feedback_seconds"]) for row in rows] == [
        ("1", "12.5"),
        ("2", ""),
        ("1", ""),
    ]
    assert rows[0]["feedback_continued_at"] != "" and rows[1]["feedback_continued_at"] == ""


@pytest.mark.parametrize("robot", ["pendulum"])
def test_no_trial_without_the_replay_gives_or_mentions_it(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    control = enrol_in_group(client, db, "control")
    target = enrol_in_group(client, db, "target")
    fetched: dict[str, str] = {}
    for who, trials in ((control, [(1, 1), (1, 2), (2, 1)]), (target, [(2, 1)])):
        if who is target:  # through phase 1 and its replays, to the phase without
            for trial in (1, 2):
                _submit(client, target, 1, trial)
                assert (
                    client.post(continue_path(1, trial), headers=target.headers).status_code == 201
                )
        for phase, trial in trials:
            client.cookies.set("teachlab_participant", who.token)
            page = client.get("/study")
            assert page.status_code == 200
            scripts = page_scripts(client, page.text, fetched)
            for text in (page.text, scripts):
                assert "learn" not in text.lower()
                assert "/trials/" not in text and "replay.js" not in text
            # No replay page either: it sends them on to where they are.
            assert client.get("/replay", follow_redirects=False).status_code == 303
            client.cookies.clear()
            _submit(client, who, phase, trial if phase == 1 else None)
            state = _state(client, who)
            assert state["step"] is None or state["step"]["kind"] == "trial"
            for asked in (learnt_path(phase, trial), continue_path(phase, trial)):
                method = client.get if asked.endswith("learnt") else client.post
                refused = method(asked, headers=who.headers)
                assert refused.status_code == 409, refused.text
                assert "no replay" in refused.json()["detail"]
                assert set(refused.json()) == {"detail"}


def test_the_paper_study_has_no_replay_anywhere(
    settings: Settings, engine: Engine, db: sessionmaker[Session]
) -> None:
    paper = app_on(settings, engine)
    with TestClient(paper) as client:
        who = enrol_in_group(client, db, "target")
        _submit(client, who, 1, None)
        state = _state(client, who)
        assert state["feedback"] == [] and state["step"]["kind"] == "trial"
        for phase in range(1, 7):  # submitted or not, guided or not: no replay
            refused = client.get(learnt_path(phase, 1), headers=who.headers)
            assert refused.status_code == 409
            assert refused.json()["detail"].startswith("there is no replay")
        export = client.get(
            "/api/admin/export/submissions.csv",
            headers={"Authorization": "Bearer test-admin-token-0123456789abcdef"},
        )
        assert "feedback_seconds" not in export.text.splitlines()[0]
    paper.state.engine.dispose()


@pytest.mark.parametrize("robot", ["pendulum"])
def test_the_learnt_movement_comes_with_the_measure_its_phase_chose(
    settings: Settings, engine: Engine, db: sessionmaker[Session], robot: str
) -> None:
    """tests/replay_spin_study.toml: P1 gives the trial's E_RMSE, P2 a summary's verdict."""
    spin = settings.model_copy(update={"study_file": TESTS / "replay_spin_study.toml"})
    application = app_on(spin, engine)
    with TestClient(application, base_url="http://testserver") as client:
        who = enrol_in_group(client, db, "target")
        at_rest = [{"q": 0.0, "qd": 0.0}, {"q": 0.0, "qd": 0.0}]
        for phase in (1, 2):
            body = {"phase": phase, "points": at_rest}
            assert client.post(SUBMIT, json=body, headers=who.headers).status_code == 201
            measure = client.get(learnt_path(phase, 1), headers=who.headers).json()["measure"]
            with db() as session:
                stored = session.scalars(select(Submission).where(Submission.phase == phase)).one()
            if phase == 1:
                assert measure == {"kind": "e_rmse", "e_rmse": stored.e_rmse}
            else:
                # The pendulum keeps spinning where the target stops: E_RMSE above that of
                # staying at the start (the target's mean distance from it).
                target = client.get("/api/skills/Spin/trajectory", params={"fps": 240}).json()
                staying = np.mean(
                    np.hypot(
                        np.subtract(target["q"][1:], target["q"][0]),
                        np.subtract(target["qd"][1:], target["qd"][0]),
                    )
                )
                assert stored.e_rmse > staying
                assert measure == {"kind": "summary", "verdict": "far"}
            went_on = client.post(continue_path(phase, 1), headers=who.headers)
            assert went_on.status_code == 201, went_on.text
    application.state.engine.dispose()
