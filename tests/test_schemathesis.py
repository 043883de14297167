"""The API against its own OpenAPI schema, for every study file in ``studies/``: no failure.

Schemathesis generates requests for every operation of ``/openapi.json`` (the explicit
examples, the coverage of every bound and enum, then random valid and invalid data) and
runs all of its checks on each answer: no server error; a status code, body, content type
and headers the schema declares; every schema-valid request accepted (2xx, or a documented
refusal the protocol gives at the moment: 401, 404, 409, 429); every schema-invalid one
refused; a missing or wrong token refused with 401. So the schema states the contract
exactly: a client generated from it sends nothing the server refuses as malformed.

The stateful phase follows the schema's links: from an enrolment, with the token it
returns, to the participant's own endpoints and from one submitted phase to the next, so
it walks participants through the study as a client reading only the schema would.

The participant and experimenter endpoints are called with a real token (a participant
enrolled in a guided group and brought to their first guided phase, and the admin token),
so the requests get past the 401 to the validation and the protocol behind it. Examples are
bounded so that the run stays short.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from itertools import count
from pathlib import Path
from typing import Any

import hypothesis
import numpy as np
import pytest
import schemathesis
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hypothesis import HealthCheck
from hypothesis.stateful import Bundle, initialize
from schemathesis.generation.stateful.state_machine import StepInput, StepOutput
from sqlalchemy.orm import sessionmaker
from study_client import BASE_URL, Enrolled, app_on, enrol_in_group, ordinary_points

import app.models  # noqa: F401 (registers the tables)
from app.bots.answers import random_answers
from app.config import Settings
from app.db import Base, create_db_engine, reading
from app.design import StudyDesign, load_design
from app.main import create_app
from app.services.integrity import backup_sqlite

# Tens of seconds a study file: the run starts these groups early (tests/conftest.py).
pytestmark = pytest.mark.slow

STUDIES = Path(__file__).resolve().parents[1] / "studies"
STUDY_FILES = sorted(STUDIES.glob("*.toml"))
ADMIN_TOKEN = "schemathesis-admin-token-0123456789abcdef"
ADMIN_HEADERS = {"Authorization": f"Bearer {ADMIN_TOKEN}"}

# The quick tier (scripts/test --quick) draws a third of the random examples and scenarios,
# to stay an inner loop; the gate draws them all. The coverage phase is the same in both.
QUICK_TIER = os.environ.get("TEACHLAB_QUICK_TIER") == "1"
# Random examples per operation (the coverage phase adds its own, one per bound and enum).
EXAMPLES_PER_OPERATION = 3 if QUICK_TIER else 10
# The figure takes a second or more to draw: a few requests show it answers as documented.
FIGURE = "/api/admin/analysis/figure.png"
FIGURE_EXAMPLES = 1
# Scenarios of the stateful phase, and the most calls in one.
SCENARIOS = 5 if QUICK_TIER else 15
STEPS_PER_SCENARIO = 8

HYPOTHESIS = {
    "deadline": None,
    "database": None,
    "derandomize": True,
    "suppress_health_check": [
        HealthCheck.too_slow,
        HealthCheck.filter_too_much,
        HealthCheck.function_scoped_fixture,
    ],
}


@dataclass(frozen=True)
class Served:
    """The app of one study file on a fresh database, and the tokens to call it with."""

    app: FastAPI
    participant: Enrolled
    admin_headers: dict[str, str]

    def headers_for(self, path: str) -> dict[str, str]:
        if path.startswith("/api/admin"):
            return self.admin_headers
        if path.startswith("/api/participants/me"):
            return self.participant.headers
        return {}


def _first_guided(design: StudyDesign) -> tuple[int, str] | None:
    """The first phase, and its first group, whose trial gives feedback while it is under
    way (the score, or the optimal action), so that those requests get past the 409."""
    for number, phase in enumerate(design.phases, start=1):
        for group, kinds in phase.feedback.items():
            if {"score", "optimal_action"} & set(kinds):
                return number, group
    return None


def _points(design: StudyDesign) -> list[dict[str, float]]:
    """``points_per_trial`` ordinary points inside the study's domain."""
    return ordinary_points(design.robot, design.points_per_trial)


def _fresh_app(study_file: Path, database: Path, *, create_tables: bool = True) -> FastAPI:
    """The app of ``study_file`` on the SQLite database at ``database``: a new one, or
    one that holds the study's tables already (``create_tables=False``)."""
    settings = Settings(
        database_url=f"sqlite:///{database}",
        study_file=study_file,
        admin_token=ADMIN_TOKEN,
        # Let the score checks through: a 429 is documented, but a 200 says more.
        score_checks_per_minute=100_000,
    )
    engine = create_db_engine(settings.database_url)
    if create_tables:
        Base.metadata.create_all(engine)
    return app_on(settings, engine)


@dataclass(frozen=True)
class Prepared:
    """A study's database with a participant of a guided group at their first guided phase
    (guided: given the score or the optimal action there), and that participant."""

    database: Path
    participant: Enrolled


@pytest.fixture(scope="session")
def prepared(tmp_path_factory: pytest.TempPathFactory) -> Callable[[Path], Prepared]:
    """Each study file's database of ``served``, made once per worker: every operation's
    test starts from a copy of it instead of enrolling and walking a participant again."""
    made: dict[Path, Prepared] = {}

    def prepare(study_file: Path) -> Prepared:
        if study_file not in made:
            database = tmp_path_factory.mktemp(f"prepared-{study_file.stem}") / "study.db"
            web_app = _fresh_app(study_file, database)
            design: StudyDesign = web_app.state.design
            guided = _first_guided(design)
            group, phase = (guided[1], guided[0]) if guided else (design.groups[0], 1)
            with TestClient(web_app, base_url=BASE_URL) as client:
                db = sessionmaker(reading(web_app.state.engine), expire_on_commit=False)
                participant = enrol_in_group(client, db, group)
                _answer_questionnaires_due(client, participant)
                while (state := _state(client, participant))["phase"] < phase:
                    _submit_trial(client, participant, design, state)
                    _answer_questionnaires_due(client, participant)
            web_app.state.engine.dispose()
            made[study_file] = Prepared(database, participant)
        return made[study_file]

    return prepare


@pytest.fixture
def served(
    request: pytest.FixtureRequest, tmp_path: Path, prepared: Callable[[Path], Prepared]
) -> Iterator[Served]:
    """The study's app on a copy of its prepared database (:func:`prepared`): each
    operation meets the participant where the walk left them, whatever the others did."""
    study = prepared(request.param)
    database = tmp_path / "study.db"
    # What was committed, the write-ahead log's pages included, as `teachlab backup` copies.
    backup_sqlite(f"sqlite:///{study.database}", database)
    web_app = _fresh_app(request.param, database, create_tables=False)
    yield Served(web_app, study.participant, ADMIN_HEADERS)
    web_app.state.engine.dispose()


def _answer_questionnaires_due(client: TestClient, participant: Enrolled) -> None:
    """Answer (validly, at random) the questionnaires that stand before the next trial."""
    rng = np.random.default_rng(0)
    while (step := _state(client, participant)["step"])["kind"] == "questionnaire":
        answers = {"answers": random_answers(step["items"], rng)}
        path = f"/api/participants/me/questionnaires/{step['name']}"
        response = client.post(path, json=answers, headers=participant.headers)
        assert response.status_code == 201, response.text


def _submit_trial(
    client: TestClient, participant: Enrolled, design: StudyDesign, state: dict[str, Any]
) -> None:
    """Submit the participant's current trial (via points, or no action at each given
    state) and go on from its replay where it has one."""
    phase, trial = state["phase"], state["trial"]
    body: dict[str, Any] = {"phase": phase, "trial": trial}
    if state["demonstration"] == "states":
        body["points"] = _points(design)
    else:
        action = 0.0 if design.robot == "pendulum" else {"fx": 0.0, "fy": 0.0}
        body["actions"] = [action] * len(state["given_states"])
    path = "/api/participants/me/demonstrations"
    submitted = client.post(path, json=body, headers=participant.headers)
    assert submitted.status_code == 201, submitted.text
    if "replay" in state["feedback"]:
        path = f"/api/participants/me/trials/{phase}/{trial}/continue"
        assert client.post(path, headers=participant.headers).status_code == 201


def _state(client: TestClient, participant: Enrolled) -> dict[str, Any]:
    return client.get("/api/participants/me", headers=participant.headers).json()


def _schema_of(study_file: Path) -> Any:
    """The study's ``/openapi.json`` as schemathesis reads it, built once per study file.

    The document is taken from the app itself rather than asked of it over ASGI
    (``from_asgi``), which would start the app: the arm's optimum searched (seconds of CPU)
    in every worker at collection, for a document that does not depend on it.
    """
    documented = create_app(Settings(database_url="sqlite://", study_file=study_file))
    schema = schemathesis.openapi.from_dict(documented.openapi())
    schema.app = documented  # where schemathesis's own probes go, as from_asgi sets it
    schema.hook("filter_failure")(_keep_unless_beyond_the_reach)
    return schema


def _keep_unless_beyond_the_reach(
    context: Any, failure: Any, case: schemathesis.Case, response: Any
) -> bool:
    """A ``filter_failure`` hook: keep every failure but one, the 422 of a via point inside
    the box but beyond a workspace's reach (the arm's |p| <= 2 m).

    JSON Schema cannot state a disc: the schema states the box (minimum, maximum) and says
    the reach in the point's description and ``x-max-reach``, so schemathesis takes such a
    point for valid data. Only a 422 whose every problem is that point's reach is dropped;
    tests/api/test_arm.py checks that answer itself.
    """
    if response.status_code != 422 or type(failure).__name__ != "RejectedPositiveData":
        return True
    problems = response.json().get("errors", [])
    return not problems or not all(
        "outside the reachable workspace" in problem["message"] for problem in problems
    )


def _per_study(study_file: Path) -> Any:
    """The study file's app as ``served``; its tests are a group of their own for xdist."""
    return pytest.mark.parametrize(
        "served",
        [pytest.param(study_file, marks=pytest.mark.study_file(study_file))],
        indirect=True,
        ids=[study_file.stem],
    )


def _stateless_test(study_file: Path, schema: Any, examples: int) -> Any:
    @_per_study(study_file)
    @schema.parametrize()
    @hypothesis.settings(max_examples=examples, **HYPOTHESIS)
    def test(case: schemathesis.Case, served: Served) -> None:
        case.call_and_validate(app=served.app, headers=served.headers_for(case.path))

    return test


def _stateful_test(study_file: Path, schema: Any) -> Any:
    enrolments = schema["/api/participants"]["POST"].as_strategy()

    @pytest.mark.study_file(study_file)
    def test(tmp_path: Path) -> None:
        databases = count()

        class Walk(schema.as_state_machine()):  # type: ignore[misc]
            """Scenarios that start with an enrolment and follow the links from its answer.

            Each scenario runs on a new database, so that the same requests get the same
            answers (Hypothesis replays scenarios). schemathesis takes the body's
            ``external_id`` for a reference to a resource nothing creates, so it would not
            start a scenario with an enrolment by itself: ``enrol`` does. The participant
            enrolled keeps their token: a request that does not carry one an enrolment gave
            (schemathesis makes up Bearer values, whose 401 the stateless tests check) is
            sent with it, or with the admin token on the experimenter's side.
            """

            def setup(self) -> None:
                self.app = _fresh_app(study_file, tmp_path / f"walk-{next(databases)}.db")
                self.issued: set[str] = set()
                self.own: dict[str, str] = {}

            def teardown(self) -> None:
                self.app.state.engine.dispose()
                super().teardown()

            @initialize(target=Bundle("catch_all"), case=enrolments)
            def enrol(self, case: schemathesis.Case) -> StepOutput:
                # As schemathesis's own first steps do: record the case, then call.
                first = StepInput.initial(case)
                self.recorder.record_case(case=case)
                self.control.record_step(first, self.recorder)
                return self.step(first)

            def get_call_kwargs(self, case: schemathesis.Case) -> dict[str, Any]:
                sent = (case.headers or {}).get("Authorization", "")
                if sent.removeprefix("Bearer ") in self.issued:
                    return {"app": self.app}
                if case.path.startswith("/api/participants/me"):
                    return {"app": self.app, "headers": self.own}
                if case.path.startswith("/api/admin"):
                    return {"app": self.app, "headers": ADMIN_HEADERS}
                return {"app": self.app}

            def after_call(self, response: Any, case: schemathesis.Case) -> None:
                super().after_call(response, case)
                if case.path == "/api/participants" and response.status_code in (200, 201):
                    token = response.json()["token"]
                    self.issued.add(token)
                    self.own = {"Authorization": f"Bearer {token}"}

        Walk.run(
            settings=hypothesis.settings(
                max_examples=SCENARIOS, stateful_step_count=STEPS_PER_SCENARIO, **HYPOTHESIS
            )
        )

    return test


# The one study file whose figure schemathesis tests: the operation and its answers are the
# same in every file, and the figure of each design (its comparisons, with data) is drawn
# by the analysis page of tests/browser/test_accessibility.py, whose walk fails on any
# failed request. Seconds saved: the figure costs a second or more a request.
FIGURE_TESTED_IN = "paper"

for _study_file in STUDY_FILES:
    _schema = _schema_of(_study_file)
    globals()[f"test_{_study_file.stem}_every_operation_answers_as_documented"] = _stateless_test(
        _study_file, _schema.exclude(path=FIGURE), EXAMPLES_PER_OPERATION
    )
    if _study_file.stem == FIGURE_TESTED_IN:
        globals()[f"test_{_study_file.stem}_the_figure_answers_as_documented"] = _stateless_test(
            _study_file, _schema.include(path=FIGURE), FIGURE_EXAMPLES
        )
    globals()[f"test_{_study_file.stem}_participants_walk_the_links"] = _stateful_test(
        _study_file, _schema
    )


def test_every_study_file_is_covered() -> None:
    assert STUDY_FILES, "studies/ holds the shipped study files"
    for study_file in STUDY_FILES:
        load_design(study_file)  # a broken file fails here, not as a missing test
        assert f"test_{study_file.stem}_participants_walk_the_links" in globals()
