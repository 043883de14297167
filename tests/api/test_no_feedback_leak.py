"""No feedback leaks (SPEC section 7, issue 11): a walk through every trial of every study
file shipped in studies/ (and the tests' studies of actions and of a training block), once
for each of its groups.

In each trial the participant gets exactly the feedback kinds the study file gives their
group there, and nothing of any other: the trial page (with every script it loads), /me,
the drafts and the submission's answer carry no score, optimal action or learnt movement
where that kind is not given, and the server refuses to hand one out (409). Where a kind is
given, the walk uses it, so that the check cannot pass by a study giving nothing.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from return_study import SetClock
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from study_client import Enrolled, app_on, enrol_in_group, ordinary_points, page_scripts

from app.bots.answers import random_answers
from app.config import Settings
from app.design import StudyDesign, load_design

TESTS = Path(__file__).resolve().parents[1]
# Every shipped study file, and the tests' own studies of action demonstrations (with the
# optimal action for one group) and of a training block with the replay.
STUDIES = [
    *sorted((TESTS.parent / "studies").glob("*.toml")),
    TESTS / "actions_study.toml",
    TESTS / "arm_actions_study.toml",
    TESTS / "trials_study.toml",
]
ME = "/api/participants/me"
PARTICIPANT_COOKIE = "teachlab_participant"
# Words and keys that carry a kind of feedback in an answer or on a page.
CARRIES = {
    "score": re.compile(r"score", re.I),
    "optimal_action": re.compile(r"optimal", re.I),
    "replay": re.compile(r"learnt|/trials/|replay\.js", re.I),
}


@pytest.fixture(params=STUDIES, ids=[path.stem for path in STUDIES])
def study_file(request: pytest.FixtureRequest) -> Path:
    return Path(request.param)


@pytest.fixture
def clock() -> SetClock:
    return SetClock()


@pytest.fixture
def web_app(
    settings: Settings, engine: Engine, study_file: Path, clock: SetClock
) -> Iterator[FastAPI]:
    application = app_on(settings.model_copy(update={"study_file": study_file}), engine)
    application.state.clock = clock
    yield application
    application.state.engine.dispose()


def _keys(value: Any) -> Iterator[str]:
    """Every key of a JSON answer, at any depth."""
    if isinstance(value, dict):
        for key, inner in value.items():
            yield str(key)
            yield from _keys(inner)
    elif isinstance(value, list):
        for inner in value:
            yield from _keys(inner)


def _action(robot: str) -> Any:
    """An action inside any bound: no torque, no force."""
    return 0.0 if robot == "pendulum" else {"fx": 0.0, "fy": 0.0}


class Walk:
    """One participant of ``group`` walking a study trial by trial."""

    def __init__(
        self, client: TestClient, design: StudyDesign, who: Enrolled, clock: SetClock
    ) -> None:
        self.client, self.design, self.who, self.clock = client, design, who, clock
        self.rng = np.random.default_rng(0)
        self.fetched: dict[str, str] = {}
        self.given: set[str] = set()
        self.has_actions = any(phase.demonstration == "actions" for phase in design.phases)

    def state(self) -> dict[str, Any]:
        response = self.client.get(ME, headers=self.who.headers)
        assert response.status_code == 200, response.text
        return response.json()

    def to_next_trial(self) -> dict[str, Any] | None:
        """Answer questionnaires and wait out return visits until a trial (or the end)."""
        while True:
            state = self.state()
            step = state["step"]
            if step is None or step["kind"] == "closed":
                return None
            if step["kind"] == "trial":
                return state
            if step["kind"] == "questionnaire":
                answers = {"answers": random_answers(step["items"], self.rng)}
                path = f"{ME}/questionnaires/{step['name']}"
                posted = self.client.post(path, json=answers, headers=self.who.headers)
                assert posted.status_code == 201, posted.text
            elif step["kind"] == "wait":  # come back as the next session opens
                self.clock.now = datetime.fromisoformat(step["opens_at"])
            else:
                raise AssertionError(f"a step the walk does not expect here: {step}")

    def check_trial(self, state: dict[str, Any]) -> None:
        phase, trial = state["phase"], state["trial"]
        expected = self.design.feedback(phase, self.who.group)
        assert state["feedback"] == list(expected), (phase, trial, self.who.group)
        self.given |= set(expected)
        self.client.cookies.set(PARTICIPANT_COOKIE, self.who.token)
        page = self.client.get("/study")
        self.client.cookies.clear()
        assert page.status_code == 200, page.text
        texts = (page.text, page_scripts(self.client, page.text, self.fetched))
        for kind, carries in CARRIES.items():
            if kind in expected:
                continue
            # /me names no key of it (its "feedback" list names only what is given), nor
            # does the page or any script it loads.
            assert not any(carries.search(key) for key in _keys(state)), (kind, phase, trial)
            for text in texts:
                assert not carries.search(text), (kind, phase, trial, self.who.group)
            refused = self._ask_for(kind, state)
            # A study without actions phases has no optimal-action route at all (404).
            refusal = 404 if kind == "optimal_action" and not self.has_actions else 409
            assert refused.status_code == refusal, (kind, phase, trial, refused.text)
            assert set(refused.json()) == {"detail"}

    def _ask_for(self, kind: str, state: dict[str, Any]) -> Any:
        phase, trial, headers = state["phase"], state["trial"], self.who.headers
        if kind == "score":
            body = {"trial": trial, "points": self._points(state)}
            return self.client.post(f"{ME}/score", json=body, headers=headers)
        if kind == "replay":
            return self.client.get(f"{ME}/trials/{phase}/{trial}/learnt", headers=headers)
        body = {"phase": phase, "trial": trial, "index": 0, "action": _action(state["robot"])}
        return self.client.post(f"{ME}/optimal-action", json=body, headers=headers)

    def _points(self, state: dict[str, Any]) -> list[dict[str, float]]:
        return ordinary_points(state["robot"], state["points_per_trial"])

    def submit(self, state: dict[str, Any]) -> None:
        phase, trial, headers = state["phase"], state["trial"], self.who.headers
        expected = state["feedback"]
        body: dict[str, Any] = {"phase": phase, "trial": trial}
        if state["demonstration"] == "actions":
            actions = [_action(state["robot"]) for _ in state["given_states"]]
            if "optimal_action" in expected:
                for index, action in enumerate(actions):
                    shown = self.client.post(
                        f"{ME}/optimal-action",
                        json={"phase": phase, "trial": trial, "index": index, "action": action},
                        headers=headers,
                    )
                    assert shown.status_code in (200, 201), shown.text
                    assert "optimal" in shown.json()
            body["actions"] = actions
        else:
            body["points"] = self._points(state)
            if "score" in expected:
                scored = self._ask_for("score", state)
                assert scored.status_code == 200, scored.text
                assert set(scored.json()) == {"score"}
        answer = self.client.post(f"{ME}/demonstrations", json=body, headers=headers)
        assert answer.status_code == 201, answer.text
        for kind, carries in CARRIES.items():
            assert not any(carries.search(key) for key in _keys(answer.json())), kind
        after = self.state()
        if "replay" in expected:
            assert after["step"] == {
                "kind": "replay",
                "phase": phase,
                "trial": trial,
                "skill": state["step"]["skill"],
            }
            learnt = self.client.get(f"{ME}/trials/{phase}/{trial}/learnt", headers=headers)
            assert learnt.status_code == 200, learnt.text
            going_on = self.client.post(f"{ME}/trials/{phase}/{trial}/continue", headers=headers)
            assert going_on.status_code == 201, going_on.text
        else:
            assert after["step"] is None or after["step"]["kind"] != "replay"
            refused = self._ask_for("replay", state)
            assert refused.status_code == 409, refused.text


@pytest.mark.parametrize("group", ["target", "control"])
def test_every_trial_gives_exactly_its_feedback_and_nothing_else(
    client: TestClient, db: sessionmaker[Session], study_file: Path, clock: SetClock, group: str
) -> None:
    design = load_design(study_file)
    walk = Walk(client, design, enrol_in_group(client, db, group), clock)
    trials = 0
    while (state := walk.to_next_trial()) is not None:
        walk.check_trial(state)
        walk.submit(state)
        trials += 1
    assert trials == sum(design.trials_of(phase) for phase in range(1, design.phases_total + 1))
    # The walk used every kind the study gives this group somewhere.
    gives = {
        kind
        for phase in range(1, design.phases_total + 1)
        for kind in design.feedback(phase, group)
    }
    assert walk.given == gives
