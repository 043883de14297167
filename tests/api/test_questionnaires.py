"""Questionnaires over the API: whose turn, drafts, validation of each kind, one submission."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from questionnaire_study import ANSWERS, write_study
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, ORDINARY, Enrolled, app_on, enrol

from app.config import Settings
from app.models import Event, QuestionnaireResponse
from app.services.events import first_broken_event

# What the database does is tested here: on PostgreSQL too (tests/conftest.py).
pytestmark = pytest.mark.every_backend

ME = "/api/participants/me"


@pytest.fixture
def web_app(settings: Settings, engine: Engine, tmp_path: Path) -> Iterator[FastAPI]:
    study = settings.model_copy(update={"study_file": write_study(tmp_path)})
    application = app_on(study, engine)
    yield application
    application.state.engine.dispose()


@pytest.fixture
def someone(client: TestClient, db: sessionmaker[Session]) -> Enrolled:
    return enrol(client, db)


def _step(client: TestClient, who: Enrolled) -> dict:
    response = client.get(ME, headers=who.headers)
    assert response.status_code == 200, response.text
    return response.json()["step"]


def _answer(client: TestClient, who: Enrolled, name: str, answers: dict) -> dict:
    response = client.post(
        f"{ME}/questionnaires/{name}", json={"answers": answers}, headers=who.headers
    )
    assert response.status_code == 201, response.text
    return response.json()


def _submit(client: TestClient, who: Enrolled, phase: int) -> dict:
    response = client.post(
        f"{ME}/demonstrations", json={"phase": phase, "points": ORDINARY}, headers=who.headers
    )
    assert response.status_code == 201, response.text
    return response.json()


def test_the_study_goes_questionnaire_trial_questionnaire_trial_questionnaire(
    client: TestClient, someone: Enrolled, db: sessionmaker[Session]
) -> None:
    step = _step(client, someone)
    assert step["kind"] == "questionnaire" and step["name"] == "about"
    kinds = [(item["name"], item["kind"], item["required"]) for item in step["items"]]
    assert kinds == [
        ("hand", "single_choice", True),
        ("languages", "multiple_choice", True),
        ("robots", "likert", True),
        ("age", "number", True),
        ("remark", "text", False),
    ]
    assert step["items"][2]["values"] == [1, 2, 3, 4, 5]
    assert step["draft"] == {}

    stored = _answer(client, someone, "about", ANSWERS["about"])
    # Multiple choices come back in the options' order; the optional text is left out.
    assert stored["answers"] == {
        "hand": "Left",
        "languages": ["Python", "C"],
        "robots": 2,
        "age": 30,
    }
    assert _step(client, someone) == {"kind": "trial", "phase": 1, "skill": "S1", "guided": False}

    assert _submit(client, someone, 1)["next_phase"] == 2
    assert _step(client, someone)["name"] == "load"
    _answer(client, someone, "load", ANSWERS["load"])
    last = _submit(client, someone, 2)
    assert (last["next_phase"], last["completed"], last["completion_code"]) == (None, False, None)

    me = client.get(ME, headers=someone.headers).json()
    assert me["completed"] is False and me["step"]["name"] == "goodbye"
    _answer(client, someone, "goodbye", ANSWERS["goodbye"])
    me = client.get(ME, headers=someone.headers).json()
    assert me["completed"] is True and me["step"] is None and me["completion_code"]

    with db() as session:
        kinds = list(
            session.scalars(
                select(Event.kind).where(Event.participant_id == someone.participant_id)
            )
        )
        assert kinds.count("questionnaire") == 3 and kinds[-1] == "completed"
        assert first_broken_event(session) is None


def test_a_trial_waits_for_the_questionnaire_before_it(
    client: TestClient, someone: Enrolled
) -> None:
    response = client.post(
        f"{ME}/demonstrations", json={"phase": 1, "points": ORDINARY}, headers=someone.headers
    )
    assert response.status_code == 409
    assert "about" in response.json()["detail"]


def test_a_questionnaire_out_of_its_turn_is_409_and_an_unknown_one_404(
    client: TestClient, someone: Enrolled
) -> None:
    for method, path in (("POST", "questionnaires"), ("PUT", "answers")):
        early = client.request(
            method, f"{ME}/{path}/load", json={"answers": ANSWERS["load"]}, headers=someone.headers
        )
        assert early.status_code == 409, early.text
        assert "'about' comes now" in early.json()["detail"]
        unknown = client.request(
            method, f"{ME}/{path}/nope", json={"answers": {}}, headers=someone.headers
        )
        assert unknown.status_code == 404


@pytest.mark.parametrize(
    ("item", "value", "message"),
    [
        ("hand", "Right-ish", "must be one of ['Right', 'Left', 'Both']"),
        ("hand", None, "is required"),
        ("languages", ["Python", "Cobol"], "['Cobol'] are not among the options"),
        ("languages", "Python", "must be a list of options"),
        ("languages", [], "choose at least one option"),
        ("robots", 6, "must be one of the scale's points 1..5"),
        ("robots", True, "must be one of the scale's points"),
        ("age", 17, "must be in [18, 99] years, got 17"),
        ("age", 30.5, "must be a whole number"),
        ("age", "30", "must be a number"),
        ("remark", "x" * 21, "may hold at most 20 characters, got 21"),
        ("remark", 3, "must be text"),
        ("nonsense", "a", "has no such item"),
    ],
)
def test_a_bad_answer_of_each_kind_is_422_naming_the_item(
    client: TestClient, someone: Enrolled, item: str, value: object, message: str
) -> None:
    answers = {**ANSWERS["about"], item: value}
    response = client.post(
        f"{ME}/questionnaires/about", json={"answers": answers}, headers=someone.headers
    )
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail.startswith(f"answers.{item}: ") and message in detail
    assert _step(client, someone)["name"] == "about"  # nothing was stored


def test_a_reload_mid_questionnaire_restores_the_draft(
    client: TestClient, someone: Enrolled
) -> None:
    partial = {"hand": "Both", "languages": ["C"], "age": 4, "remark": "half a"}
    response = client.put(f"{ME}/answers/about", json={"answers": partial}, headers=someone.headers)
    assert response.status_code == 204, response.text
    assert _step(client, someone)["draft"] == partial  # unfinished values (age 4) included
    bad = client.put(
        f"{ME}/answers/about", json={"answers": {"hand": {"x": 1}}}, headers=someone.headers
    )
    assert bad.status_code == 422 and bad.json()["detail"].startswith("answers.hand: ")


def test_a_repeat_gets_the_same_body_and_answers_never_change(
    client: TestClient, someone: Enrolled, db: sessionmaker[Session]
) -> None:
    first = _answer(client, someone, "about", ANSWERS["about"])
    again = client.post(
        f"{ME}/questionnaires/about", json={"answers": ANSWERS["about"]}, headers=someone.headers
    )
    assert again.status_code == 200 and again.json() == first
    other = client.post(
        f"{ME}/questionnaires/about",
        json={"answers": {**ANSWERS["about"], "age": 31}},
        headers=someone.headers,
    )
    assert other.status_code == 409 and "cannot change" in other.json()["detail"]
    draft = client.put(
        f"{ME}/answers/about", json={"answers": {"age": 40}}, headers=someone.headers
    )
    assert draft.status_code == 409
    with db() as session:
        stored = session.scalars(select(QuestionnaireResponse)).one()
        assert stored.answers["age"] == 30


def test_the_questionnaire_page_shows_every_item_with_its_draft(
    web_app: FastAPI, db: sessionmaker[Session]
) -> None:
    with TestClient(web_app, base_url=BASE_URL) as browser:
        consent = browser.post("/api/participants", json={"consent": True})
        assert consent.status_code == 201
        browser.put(f"{ME}/answers/about", json={"answers": {"hand": "Left", "age": 44}})
        page = browser.get("/instructions")  # a newcomer's first page: the questionnaire first
        assert page.url.path == "/questionnaire"
        html = page.text
        assert '<legend>Which hand do you write with? <span class="required">' in html
        assert 'name="hand" value="Left"\n                 checked' in html
        assert 'value="44"' in html and 'maxlength="20"' in html
        assert browser.get("/study").url.path == "/questionnaire"


def test_the_export_has_the_answers_long_and_wide_and_the_codebook_codes_them(
    client: TestClient, someone: Enrolled, engine: Engine, web_app: FastAPI
) -> None:
    import csv
    import io
    import json

    from app.services.export import codebook_markdown, iter_table

    design = web_app.state.design
    _answer(client, someone, "about", {**ANSWERS["about"], "remark": "=1+1"})
    long_text = "".join(iter_table(engine, "answers", "csv", design))
    long_rows = list(csv.DictReader(io.StringIO(long_text)))
    assert [(r["questionnaire"], r["item"], r["value"]) for r in long_rows] == [
        ("about", "hand", "Left"),
        ("about", "languages", '["Python","C"]'),
        ("about", "robots", "2"),
        ("about", "age", "30"),
        ("about", "remark", "'=1+1"),  # neutralised as every CSV text cell
    ]
    as_json = json.loads("".join(iter_table(engine, "answers", "json", design)))
    assert as_json[1]["value"] == ["Python", "C"] and as_json[4]["value"] == "=1+1"
    (wide,) = csv.DictReader(io.StringIO("".join(iter_table(engine, "summary", "csv", design))))
    assert (wide["about__hand"], wide["about__age"], wide["load__mental"]) == ("Left", "30", "")
    codebook = codebook_markdown(design)
    assert "## answers.csv, answers.json" in codebook
    assert (
        "| mental | likert | Mental Demand | 21-point scale 0 (Very Low) to 100 (Very High) "
        "in steps of 5 |" in codebook
    )
    assert "| remark | text | Anything else? | free text, at most 20 characters; empty" in codebook


def test_the_schema_gives_each_questionnaire_its_exact_body_and_a_study_without_no_routes(
    client: TestClient, settings: Settings, engine: Engine
) -> None:
    schema = client.get("/openapi.json").json()
    paths = schema["paths"]
    for name in ("about", "load", "goodbye"):
        submit = paths[f"/api/participants/me/questionnaires/{name}"]["post"]
        assert {"200", "201", "409", "422"} <= set(submit["responses"])
    # Each submission's body is exact: every item's answer with its type.
    about = paths["/api/participants/me/questionnaires/about"]["post"]
    ref = about["requestBody"]["content"]["application/json"]["schema"]["$ref"]
    answers = schema["components"]["schemas"][ref.rsplit("/", 1)[1]]["properties"]["answers"]
    assert answers["required"] == ["hand", "languages", "robots", "age"]
    assert answers["additionalProperties"] is False
    items = answers["properties"]
    assert items["hand"]["enum"] == ["Right", "Left", "Both"]
    assert items["languages"]["items"]["enum"] == ["Python", "C", "None of these"]
    assert items["languages"]["uniqueItems"] and items["languages"]["minItems"] == 1
    assert (items["robots"]["type"], items["robots"]["enum"]) == ("integer", [1, 2, 3, 4, 5])
    assert (items["age"]["type"], items["age"]["minimum"], items["age"]["maximum"]) == (
        "integer",
        18,
        99,
    )
    assert items["remark"]["anyOf"] == [{"type": "string", "maxLength": 20}, {"type": "null"}]
    (draft_name,) = paths["/api/participants/me/answers/{name}"]["put"]["parameters"]
    assert draft_name["schema"]["enum"] == ["about", "load", "goodbye"]
    assert "/api/participants/me/answers/{name}" in paths
    paper = app_on(settings, engine)
    with TestClient(paper, base_url=BASE_URL) as paper_client:
        paper_paths = paper_client.get("/openapi.json").json()["paths"]
    assert not any("questionnaires" in path or "answers" in path for path in paper_paths)
