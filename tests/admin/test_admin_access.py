"""Every experimenter route needs the admin token; signing in and out with the cookie."""

from __future__ import annotations

import re

import pytest
from admin_helpers import ADMIN_TOKEN, BASE_URL, enrol
from fastapi import APIRouter
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient

from app.routes import admin
from app.services.admin_auth import ADMIN_COOKIE

# Routes that work without being signed in, by design: the sign-in form and signing out.
OPEN_ROUTES = {"/admin/login", "/admin/logout"}


def _routes(router: APIRouter) -> list[tuple[str, str]]:
    """(method, path) of the router's routes, with 1 for every path parameter."""
    return [
        (method, re.sub(r"\{[^}]+\}", "1", route.path))
        for route in router.routes
        if isinstance(route, APIRoute) and route.path not in OPEN_ROUTES
        for method in sorted(route.methods)
    ]


API_ROUTES = _routes(admin.api)
PAGE_ROUTES = _routes(admin.pages)


def test_the_experimenter_side_has_pages_and_api() -> None:
    paths = {path for _, path in API_ROUTES + PAGE_ROUTES}
    for expected in (
        "/admin",
        "/admin/participants/1",
        "/api/admin/progress",
        "/api/admin/results",
        "/api/admin/participants/1",
    ):
        assert expected in paths


def test_every_admin_api_path_the_app_serves_is_one_of_the_guarded_routes(
    client: TestClient,
) -> None:
    served = {
        (method.upper(), re.sub(r"\{[^}]+\}", "1", path))
        for path, operations in client.get("/openapi.json").json()["paths"].items()
        if path.startswith("/api/admin")
        for method in operations
    }
    assert served == set(API_ROUTES)


@pytest.mark.parametrize(
    "headers",
    [
        {},
        {"Authorization": "Bearer wrong-token"},
        {"Authorization": f"Bearer {ADMIN_TOKEN}x"},
        {"Authorization": f"Basic {ADMIN_TOKEN}"},
        {"Cookie": f"{ADMIN_COOKIE}=v1.1.abc"},
    ],
    ids=["none", "wrong", "longer", "not-bearer", "forged-cookie"],
)
def test_every_admin_api_route_answers_401_without_the_token(
    client: TestClient, headers: dict[str, str]
) -> None:
    for method, path in API_ROUTES:
        response = client.request(method, path, headers=headers)
        assert response.status_code == 401, (method, path, response.status_code)
        assert response.headers["www-authenticate"] == "Bearer"
        assert "admin token" in response.json()["detail"]


def test_every_admin_page_sends_a_browser_to_the_sign_in_form(client: TestClient) -> None:
    for method, path in PAGE_ROUTES:
        response = client.request(method, path, headers={"Authorization": "Bearer wrong"})
        assert response.status_code == 303, (method, path)
        assert response.headers["location"].startswith("/admin/login?next=")


def test_a_participant_token_opens_no_admin_route(client: TestClient) -> None:
    participant = enrol(client)
    token = participant["Authorization"].removeprefix("Bearer ")
    for method, path in API_ROUTES:
        as_bearer = client.request(method, path, headers=participant)
        assert as_bearer.status_code == 401, (method, path)
        as_cookie = client.request(method, path, headers={"Cookie": f"{ADMIN_COOKIE}={token}"})
        assert as_cookie.status_code == 401, (method, path)
    for method, path in PAGE_ROUTES:
        assert client.request(method, path, headers=participant).status_code == 303


def test_the_bearer_token_opens_the_api(client: TestClient, bearer: dict[str, str]) -> None:
    assert client.get("/api/admin/progress", headers=bearer).status_code == 200


def test_sign_in_with_the_form_sets_a_strict_http_only_cookie(client: TestClient) -> None:
    response = client.post(
        "/admin/login",
        data={"token": ADMIN_TOKEN, "next": "/admin/participants/7"},
        headers={"Origin": BASE_URL},
    )
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/participants/7"
    cookie = response.headers["set-cookie"]
    assert cookie.startswith(f"{ADMIN_COOKIE}=")
    assert "HttpOnly" in cookie
    assert "SameSite=strict" in cookie or "SameSite=Strict" in cookie
    assert ADMIN_TOKEN not in cookie, "the cookie must not carry the token itself"
    assert client.get("/api/admin/progress").status_code == 200
    assert client.get("/admin").status_code == 200


def test_sign_out_ends_the_session(client: TestClient) -> None:
    client.post("/admin/login", data={"token": ADMIN_TOKEN}, headers={"Origin": BASE_URL})
    assert client.get("/admin").status_code == 200
    response = client.post("/admin/logout", headers={"Origin": BASE_URL})
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/login"
    assert client.get("/admin").status_code == 303
    assert client.get("/api/admin/progress").status_code == 401


def test_the_printed_link_signs_in_and_drops_the_token_from_the_address(
    client: TestClient,
) -> None:
    response = client.get("/admin/login", params={"token": ADMIN_TOKEN})
    assert response.status_code == 303
    assert response.headers["location"] == "/admin"
    assert client.get("/admin").status_code == 200


def test_a_wrong_token_shows_the_form_again_with_401(client: TestClient) -> None:
    response = client.post("/admin/login", data={"token": "guess"}, headers={"Origin": BASE_URL})
    assert response.status_code == 401
    assert "not right" in response.text
    assert ADMIN_COOKIE not in response.headers.get("set-cookie", "")
    assert client.get("/admin/login", params={"token": "guess"}).status_code == 401


def test_sign_in_never_redirects_to_another_site(client: TestClient) -> None:
    for target in ("https://evil.example/", "//evil.example/admin", "/api/participants"):
        response = client.post(
            "/admin/login",
            data={"token": ADMIN_TOKEN, "next": target},
            headers={"Origin": BASE_URL},
        )
        assert response.headers["location"] == "/admin", target


@pytest.mark.parametrize("path", ["/admin/login", "/admin/logout"])
def test_cross_site_form_posts_are_refused(client: TestClient, path: str) -> None:
    for headers in ({"Origin": "https://evil.example"}, {"Referer": "https://evil.example/x"}, {}):
        response = client.post(path, data={"token": ADMIN_TOKEN}, headers=headers)
        assert response.status_code == 403, (path, headers)
        assert "cross-site" in response.json()["detail"]


def test_a_signed_in_browser_cannot_be_signed_out_by_another_site(client: TestClient) -> None:
    client.post("/admin/login", data={"token": ADMIN_TOKEN}, headers={"Origin": BASE_URL})
    client.post("/admin/logout", headers={"Origin": "https://evil.example"})
    assert client.get("/admin").status_code == 200


def test_sign_in_is_rate_limited_per_client_with_429(client: TestClient) -> None:
    answers = [
        client.post("/admin/login", data={"token": f"guess-{i}"}, headers={"Origin": BASE_URL})
        for i in range(11)
    ]
    assert [a.status_code for a in answers[:10]] == [401] * 10
    assert answers[10].status_code == 429
    assert int(answers[10].headers["retry-after"]) >= 1
    assert "too many sign-in attempts" in answers[10].json()["detail"]
    # Even the right token waits: a guesser must not learn that a guess was right.
    right = client.post("/admin/login", data={"token": ADMIN_TOKEN}, headers={"Origin": BASE_URL})
    assert right.status_code == 429
