"""The API against its own OpenAPI schema: no 500, every answer as documented.

Schemathesis generates requests for every operation of ``/openapi.json``, valid and
invalid, and checks each answer: no server error, a status code and body the schema
declares for the operation, the declared content type and headers. The participant and
experimenter endpoints are called with a real token, so the generated requests get past
the 401 to the validation and the protocol behind it. A bounded number of examples per
operation keeps the run short.

Each operation is its own test, on a fresh database. (Schemathesis's own pytest fixture
loader does not run under this pytest, so the operations are listed from the schema and
each one's Hypothesis strategy is driven here.)
"""

from __future__ import annotations

import hypothesis
import pytest
import schemathesis
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.specs.openapi.checks import positive_data_acceptance
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, enrol

from app.config import Settings
from app.main import create_app

EXAMPLES_PER_OPERATION = 25


def _operations() -> list[tuple[str, str]]:
    """(method, path) of every operation the app documents."""
    documented = create_app(Settings(database_url="sqlite://")).openapi()["paths"]
    return [(method.upper(), path) for path, item in documented.items() for method in item]


def _bearers(web_app: FastAPI, db: sessionmaker[Session], app_settings: Settings) -> dict:
    """Bearer headers of an enrolled participant and of the experimenter."""
    assert app_settings.admin_token is not None
    with TestClient(web_app, base_url=BASE_URL) as client:
        participant = enrol(client, db)
    return {
        "participant": participant.headers,
        "admin": {"Authorization": f"Bearer {app_settings.admin_token.get_secret_value()}"},
    }


@pytest.mark.parametrize(("method", "path"), _operations())
def test_every_operation_answers_as_documented(
    web_app: FastAPI,
    db: sessionmaker[Session],
    settings: Settings,
    method: str,
    path: str,
) -> None:
    operation = schemathesis.openapi.from_asgi("/openapi.json", web_app)[path][method]
    bearer = _bearers(web_app, db, settings)[
        "admin" if path.startswith("/api/admin") else "participant"
    ]
    cases = st.one_of(
        operation.as_strategy(GenerationMode.POSITIVE),
        operation.as_strategy(GenerationMode.NEGATIVE),
    )

    @given(case=cases)
    @hypothesis.settings(
        max_examples=EXAMPLES_PER_OPERATION,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
        database=None,
    )
    def answers_as_documented(case: schemathesis.Case) -> None:
        # A request the schema allows may still be refused, as documented: the study file
        # decides how many points a trial takes and the box they lie in (422 naming the
        # field), and the protocol refuses another phase or a score outside a guided trial
        # (409). So the one check that expects every schema-valid request to succeed does
        # not apply; every other one does.
        case.call_and_validate(headers=bearer, excluded_checks=[positive_data_acceptance])

    answers_as_documented()
