"""The page of an actions trial as the server renders it (SPEC 7), for the pendulum and the
arm: the given states and the action's inputs within the phase's bound, the drafts and the
confirmed actions a reload shows again, and no trace of the optimal action (its button, its
script, its words or a value) in a trial that does not give it.

The browser side (drawing, keys, confirming, submitting) is
tests/browser/test_actions_page.py."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from study_client import ORDINARY, Enrolled, app_on, enrol_in_group, page_scripts

from app.config import Settings

TESTS = Path(__file__).resolve().parents[1]
PENDULUM_STUDY = TESTS / "actions_study.toml"
ARM_STUDY = TESTS / "arm_actions_study.toml"
ME = "/api/participants/me"
SUBMIT = "/api/participants/me/demonstrations"
REVEAL = "/api/participants/me/optimal-action"
DRAFT = "/api/participants/me/draft"
ARM_FIRST_POINTS = [
    {"px": 0.6 + 0.1 * k, "py": 0.5 + 0.1 * k, "pxd": 0.1, "pyd": 0.0} for k in range(5)
]


class _Inputs(HTMLParser):
    """Every <input>, <button> and module <script> of a page, by id (scripts by src)."""

    def __init__(self) -> None:
        super().__init__()
        self.inputs: dict[str, dict[str, str]] = {}
        self.buttons: set[str] = set()
        self.scripts: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = {name: value or "" for name, value in attrs}
        if tag == "input":
            self.inputs[attributes["id"]] = attributes
        elif tag == "button" and "id" in attributes:
            self.buttons.add(attributes["id"])
        elif tag == "script" and attributes.get("type") == "module":
            self.scripts.append(attributes["src"])


def _parsed(html: str) -> _Inputs:
    parser = _Inputs()
    parser.feed(html)
    return parser


def _json_block(html: str, block_id: str) -> dict:
    match = re.search(
        rf'<script type="application/json" id="{block_id}">(.*?)</script>', html, re.S
    )
    assert match is not None, f"the page has no {block_id} block"
    return json.loads(match.group(1))


@pytest.fixture
def web_app(
    settings: Settings, engine: Engine, request: pytest.FixtureRequest
) -> Iterator[FastAPI]:
    study = getattr(request, "param", PENDULUM_STUDY)
    application = app_on(settings.model_copy(update={"study_file": study}), engine)
    yield application
    application.state.engine.dispose()


def _page(client: TestClient, who: Enrolled) -> str:
    response = client.get("/study", headers=who.headers)
    assert response.status_code == 200, response.text
    return response.text


def _to_actions_block(client: TestClient, db: sessionmaker[Session], group: str) -> Enrolled:
    who = enrol_in_group(client, db, group)
    first = client.post(SUBMIT, json={"phase": 1, "points": ORDINARY}, headers=who.headers)
    assert first.status_code == 201, first.text
    return who


def test_the_pendulum_trial_shows_its_given_states_and_a_torque_within_u_max(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    target = _to_actions_block(client, db, "target")
    html = _page(client, target)
    page = _parsed(html)

    torque = page.inputs["action-u"]
    assert (torque["type"], torque["min"], torque["max"], torque["step"]) == (
        "range",
        "-20.0",
        "20.0",
        "0.1",
    )
    assert '<label for="action-u">Torque</label>' in html
    assert {"previous-state", "next-state", "submit", "confirm-action"} <= page.buttons
    assert "State 1 of 3" in html and "Trial 1 of 3" in html
    data = _json_block(html, "actions-trial")
    assert data["given_states"] == [
        {"q": 0.5, "qd": -1.0},
        {"q": -1.0, "qd": 2.0},
        {"q": 2.0, "qd": 0.0},
    ]
    assert (data["bound"], data["actions"], data["confirmed"]) == (20.0, [None] * 3, [])
    assert [src.rsplit("/", 1)[-1] for src in page.scripts] == ["actions.js", "optimal-action.js"]
    # The canvas has its words, and the drawing's legend names each arrow.
    assert 'id="state-canvas" width="480" height="360" role="img"' in html
    assert "Your action: orange arrow" in html
    assert "The optimal action, after you confirm: green arrow" in html


def test_a_reload_shows_the_saved_actions_and_the_confirmed_one_with_its_optimal_action(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    target = _to_actions_block(client, db, "target")
    draft = client.put(
        DRAFT, json={"phase": 2, "trial": 1, "actions": [None, -2.5, 4.0]}, headers=target.headers
    )
    assert draft.status_code == 204, draft.text
    reveal = client.post(
        REVEAL, json={"phase": 2, "trial": 1, "index": 0, "action": 1.5}, headers=target.headers
    )
    assert reveal.status_code == 200, reveal.text

    data = _json_block(_page(client, target), "actions-trial")
    assert data["actions"] == [None, -2.5, 4.0]
    # What the server recorded, so that the page fixes that state's inputs and draws both.
    assert data["confirmed"] == [{"index": 0, "action": 1.5, "optimal": reveal.json()["optimal"]}]


@pytest.mark.parametrize("group, phase", [("control", 2), ("target", 3)])
def test_a_trial_without_the_optimal_action_carries_none_of_it(
    client: TestClient, db: sessionmaker[Session], group: str, phase: int
) -> None:
    who = _to_actions_block(client, db, group)
    if phase == 3:
        for trial in (1, 2, 3):
            for index, torque in enumerate([1.0, -1.0, 0.5]):
                body = {"phase": 2, "trial": trial, "index": index, "action": torque}
                assert client.post(REVEAL, json=body, headers=who.headers).status_code == 200
            body = {"phase": 2, "trial": trial, "actions": [1.0, -1.0, 0.5]}
            assert client.post(SUBMIT, json=body, headers=who.headers).status_code == 201
            # The replay of the trial comes before the next one.
            state = client.get(ME, headers=who.headers).json()
            if state["step"]["kind"] == "replay":
                went_on = client.post(f"{ME}/trials/2/{trial}/continue", headers=who.headers)
                assert went_on.status_code == 201, went_on.text
    state = client.get(ME, headers=who.headers).json()
    assert (state["phase"], state["demonstration"]) == (phase, "actions")
    assert "optimal_action" not in state["feedback"]

    html = _page(client, who)
    page = _parsed(html)
    assert "optimal" not in html.lower()
    assert "confirm-action" not in page.buttons
    assert "confirmed" not in _json_block(html, "actions-trial")
    assert "optimal" not in page_scripts(client, html, {}).lower()


@pytest.mark.parametrize("web_app", [ARM_STUDY], indirect=True)
def test_the_arm_trial_sets_a_force_with_two_inputs_within_f_max(
    client: TestClient, db: sessionmaker[Session]
) -> None:
    target = enrol_in_group(client, db, "target")
    first = client.post(
        SUBMIT, json={"phase": 1, "points": ARM_FIRST_POINTS}, headers=target.headers
    )
    assert first.status_code == 201, first.text
    draft = client.put(
        DRAFT,
        json={"phase": 2, "actions": [{"fx": 3.0, "fy": -4.0}, None, None, None, None]},
        headers=target.headers,
    )
    assert draft.status_code == 204, draft.text

    html = _page(client, target)
    page = _parsed(html)
    for name, label in [("fx", "Force x in N (to the right)"), ("fy", "Force y in N (upwards)")]:
        field = page.inputs[f"action-{name}"]
        assert (field["type"], field["min"], field["max"], field["step"]) == (
            "number",
            "-15.0",
            "15.0",
            "0.1",
        )
        assert f'<label for="action-{name}">{label}</label>' in html
    assert "action-u" not in page.inputs and "Torque" not in html
    assert "State 1 of 5" in html and "at most 15.0 N strong" in html
    data = _json_block(html, "actions-trial")
    assert data["given_states"][1] == {"px": 0.8, "py": 0.4, "pxd": 0.1, "pyd": 0.0}
    assert data["actions"] == [{"fx": 3.0, "fy": -4.0}, None, None, None, None]
    assert _json_block(html, "robot")["link_lengths"]
    assert 'data-robot="arm"' in html
