"""The OpenAPI schema documents every answer with its body, the admin API's included."""

from __future__ import annotations

from fastapi.testclient import TestClient

ADMIN_MODELS = {
    "/api/admin/progress": "Progress",
    "/api/admin/results": "Results",
    "/api/admin/participants/{participant_id}": "ParticipantDetail",
    "/api/admin/analysis": "Analysis",
}


def test_every_answer_but_204_has_a_documented_body(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    undocumented = [
        f"{method.upper()} {path} {status}"
        for path, item in paths.items()
        for method, operation in item.items()
        for status, response in operation["responses"].items()
        if status != "204"
        and not any(
            media.get("schema") is not None for media in response.get("content", {}).values()
        )
    ]
    assert undocumented == []


def test_the_admin_api_declares_its_response_models(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    paths = schema["paths"]
    for path, model in ADMIN_MODELS.items():
        answer = paths[path]["get"]["responses"]["200"]["content"]["application/json"]
        assert answer["schema"]["$ref"] == f"#/components/schemas/{model}"
        assert schema["components"]["schemas"][model]["properties"]
    figure = paths["/api/admin/analysis/figure.png"]["get"]["responses"]["200"]["content"]
    assert figure == {"image/png": {"schema": {"type": "string", "format": "binary"}}}
    table = paths["/api/admin/export/{table}.{file_format}"]["get"]
    assert set(table["responses"]["200"]["content"]) == {
        "text/csv; charset=utf-8",
        "application/json",
    }
    assert table["parameters"][0]["schema"]["enum"] == [
        "participants",
        "submissions",
        "events",
        "summary",
    ]
    assert set(paths["/api/admin/export.zip"]["get"]["responses"]["200"]["content"]) == {
        "application/zip"
    }
    assert {"AdminToken", "AdminSession", "ParticipantToken", "ParticipantCookie"} <= set(
        schema["components"]["securitySchemes"]
    )


def test_the_enrolment_links_to_the_participants_endpoints(client: TestClient) -> None:
    enrol = client.get("/openapi.json").json()["paths"]["/api/participants"]["post"]
    links = enrol["responses"]["201"]["links"]
    assert {link["operationId"] for link in links.values()} == {
        "my_state",
        "save_draft",
        "log_event",
        "check_score",
        "submit_demonstration",
    }
    assert links["state"]["parameters"] == {
        "header.Authorization": "Bearer {$response.body#/token}"
    }


def test_the_participants_own_endpoints_name_their_credentials(client: TestClient) -> None:
    """Every /api/participants/me... operation takes the token as a Bearer header or the
    cookie (either will do), and the schema describes both; the enrolment takes none."""
    schema = client.get("/openapi.json").json()
    either = [{"ParticipantToken": []}, {"ParticipantCookie": []}]
    own = {
        f"{method.upper()} {path}": operation.get("security")
        for path, item in schema["paths"].items()
        if path.startswith("/api/participants/me")
        for method, operation in item.items()
    }
    assert {"GET /api/participants/me", "POST /api/participants/me/events"} <= set(own)
    assert {name: security for name, security in own.items() if security != either} == {}
    assert "security" not in schema["paths"]["/api/participants"]["post"]
    schemes = schema["components"]["securitySchemes"]
    assert schemes["ParticipantToken"] == {
        "type": "http",
        "scheme": "bearer",
        "description": "The token from POST /api/participants.",
    }
    assert schemes["ParticipantCookie"] == {
        "type": "apiKey",
        "in": "cookie",
        "name": "teachlab_participant",
        "description": "The same token as the cookie the enrolment sets (browsers).",
    }
