"""studies/followup.toml, the follow-up's design (issue 11): the design the file states, and
its arm variant, made by the five changes its comment lists, loaded and served: a target
participant of the arm sets forces at the arm's given states, watches the replay and is
shown the optimal force in the training block. (tests/api/test_no_feedback_leak.py walks
the pendulum file itself, every trial for each group.)"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from study_client import Enrolled, app_on, enrol_in_group

from app.config import Settings
from app.design import StudyDesign, load_design
from app.routes.api import PARTICIPANT_COOKIE
from app.teaching import get_skill, optimal_actions

FOLLOWUP = Path(__file__).resolve().parents[2] / "studies" / "followup.toml"
ME = "/api/participants/me"
SUBMIT = f"{ME}/demonstrations"


def arm_variant(text: str) -> str:
    """The study file's text with the changes its comment lists for the arm, each taken from
    that comment (the given states, F_max), so that the comment is what is tested."""
    comment_block = re.search(r"(?m)^#\s+given_states = \[\n((?:#.*\n)+?)#\s+\]\n", text)
    assert comment_block is not None, "the comment lists the arm's given states"
    states = [line.lstrip("# ").rstrip(",") for line in comment_block.group(1).splitlines()]
    bound = re.search(r"(?m)^#\s+5\. in each phase, F_max = ([0-9.]+) for u_max = 20\.0", text)
    assert bound is not None, "the comment gives the arm's F_max"
    changed = re.sub(r'(?m)^skills = \["S1", "S2"\]$', 'skills = ["A1", "A2"]', text)
    changed = re.sub(r'(?m)^skill = "S([12])"$', r'skill = "A\1"', changed)
    changed = re.sub(r"(?m)^v_max = 5\.0$", "v_max = 1.5", changed)
    changed = re.sub(
        r"(?m)^given_states = \[\{q = .*\]$", f"given_states = [{', '.join(states)}]", changed
    )
    changed = re.sub(r"(?m)^u_max = 20\.0$", f"F_max = {bound.group(1)}", changed)
    return 'robot = "arm"\npoints_per_trial = 5\n' + changed


def _shape(design: StudyDesign) -> list[tuple[object, ...]]:
    """Each phase's trials, demonstration and the feedback of the target and control group."""
    return [
        (phase.trials, phase.demonstration, *(phase.feedback_of(g) for g in design.groups))
        for phase in design.phases
    ]


FOLLOWUP_SHAPE = [
    (1, "actions", ("replay",), ("replay",)),
    (1, "actions", ("replay",), ("replay",)),
    (8, "actions", ("optimal_action", "replay"), ("replay",)),
    (1, "actions", ("replay",), ("replay",)),
    (1, "actions", ("replay",), ("replay",)),
]


def test_the_file_is_the_follow_up_design() -> None:
    design = load_design(FOLLOWUP)
    assert design.robot == "pendulum"
    assert [phase.skill for phase in design.phases] == ["S1", "S2", "S1", "S1", "S2"]
    assert _shape(design) == FOLLOWUP_SHAPE
    comparisons = {
        c.name: (c.measures, (c.earlier.phase, c.earlier.trial), (c.later.phase, c.later.trial))
        for c in design.comparisons
    }
    assert comparisons == {
        "training": (("e_l2", "e_rmse"), (1, 1), (3, 8)),
        "retention": (("e_l2", "e_rmse"), (1, 1), (4, 1)),
        "generalisation": (("e_l2", "e_rmse"), (2, 1), (5, 1)),
    }


@pytest.fixture
def arm_file(tmp_path: Path) -> Path:
    path = tmp_path / "followup-arm.toml"
    path.write_text(arm_variant(FOLLOWUP.read_text(encoding="utf-8")), encoding="utf-8")
    return path


@pytest.fixture
def web_app(settings: Settings, engine: Engine, arm_file: Path) -> Iterator[FastAPI]:
    application = app_on(settings.model_copy(update={"study_file": arm_file}), engine)
    yield application
    application.state.engine.dispose()


def _forces(count: int, phase: int) -> list[dict[str, float]]:
    """Forces inside F_max = 5 N, different at each state and in each phase."""
    return [{"fx": 0.5 * (i + 1), "fy": -0.25 * phase} for i in range(count)]


def _submit_and_continue(client: TestClient, who: Enrolled, phase: int, trial: int) -> None:
    state = client.get(ME, headers=who.headers).json()
    body = {"phase": phase, "trial": trial, "actions": _forces(5, phase)}
    assert client.post(SUBMIT, json=body, headers=who.headers).status_code == 201
    learnt = client.get(f"{ME}/trials/{phase}/{trial}/learnt?fps=10", headers=who.headers)
    assert learnt.status_code == 200, learnt.text
    assert {"px", "py", "q1", "q2"} <= set(learnt.json()["learnt"])
    assert learnt.json()["skill"] == state["skill"]
    going_on = client.post(f"{ME}/trials/{phase}/{trial}/continue", headers=who.headers)
    assert going_on.status_code == 201, going_on.text


def test_the_arm_variant_is_served_with_forces_replays_and_the_optimal_force(
    arm_file: Path, client: TestClient, db: sessionmaker[Session], settings: Settings
) -> None:
    design = load_design(arm_file)
    assert design.robot == "arm"
    assert [phase.skill for phase in design.phases] == ["A1", "A2", "A1", "A1", "A2"]
    assert _shape(design) == FOLLOWUP_SHAPE
    assert {c.name for c in design.comparisons} == {"training", "retention", "generalisation"}

    target = enrol_in_group(client, db, "target")
    state = client.get(ME, headers=target.headers).json()
    assert (state["robot"], state["demonstration"]) == ("arm", "actions")
    assert (state["action_bound"], state["feedback"]) == (5.0, ["replay"])
    given = state["given_states"]
    assert len(given) == 5 and all(set(point) == {"px", "py", "pxd", "pyd"} for point in given)
    beyond = {"phase": 1, "trial": 1, "actions": [{"fx": 4.0, "fy": 4.0}] * 5}  # |F| = 5.66 N
    refused = client.post(SUBMIT, json=beyond, headers=target.headers)
    assert refused.status_code == 422 and "actions[0]" in refused.json()["detail"]

    body = {"phase": 1, "trial": 1, "actions": _forces(5, 1)}
    assert client.post(SUBMIT, json=body, headers=target.headers).status_code == 201
    client.cookies.set(PARTICIPANT_COOKIE, target.token)
    replay_page = client.get("/replay")  # in the words of what they submitted
    client.cookies.clear()
    assert replay_page.status_code == 200
    assert "from the actions you just submitted" in replay_page.text
    going_on = client.post(f"{ME}/trials/1/1/continue", headers=target.headers)
    assert going_on.status_code == 201
    _submit_and_continue(client, target, 2, 1)
    state = client.get(ME, headers=target.headers).json()
    assert (state["phase"], state["trial"], state["trials_total"]) == (3, 1, 8)
    assert state["feedback"] == ["optimal_action", "replay"]
    states = np.array([[point[name] for name in ("px", "py", "pxd", "pyd")] for point in given])
    optimal = optimal_actions(get_skill("A1"), states)
    for index, force in enumerate(_forces(5, 3)):
        body = {"phase": 3, "trial": 1, "index": index, "action": force}
        shown = client.post(f"{ME}/optimal-action", json=body, headers=target.headers)
        assert shown.status_code == 200, shown.text
        answer = shown.json()["optimal"]
        assert [answer["fx"], answer["fy"]] == pytest.approx(optimal[index].tolist())
    _submit_and_continue(client, target, 3, 1)
    assert client.get(ME, headers=target.headers).json()["trial"] == 2

    # The experimenter's record of them: the actions trials have no noise and no score.
    admin = {"Authorization": f"Bearer {settings.admin_token.get_secret_value()}"}
    record = client.get(f"/api/admin/participants/{target.participant_id}", headers=admin)
    assert record.status_code == 200, record.text
    submissions = record.json()["submissions"]
    assert [(s["phase"], s["noise"], s["score"]) for s in submissions] == [
        (1, None, None),
        (2, None, None),
        (3, None, None),
    ]
