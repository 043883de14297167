"""Every experimenter route needs the admin token; signing in and out with the cookie."""

from __future__ import annotations

import re

import pytest
from fastapi import APIRouter
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker
from study_client import BASE_URL, enrol

from app.routes import admin
from app.services.admin_auth import ADMIN_COOKIE

# Routes that work without being signed in, by design: the sign-in form and signing out.
OPEN_ROUTES = {"/admin/login", "/admin/logout"}
SAME_SITE = {"Origin": BASE_URL}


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


def _sign_in(client: TestClient, token: str) -> None:
    response = client.post("/admin/login", data={"token": token}, headers=SAME_SITE)
    assert response.status_code == 303, response.text


def test_the_experimenter_side_has_its_pages_and_api() -> None:
    paths = {path for _, path in API_ROUTES + PAGE_ROUTES}
    expected = {
        "/admin",
        "/admin/analysis",
        "/admin/participants/1",
        "/api/admin/progress",
        "/api/admin/results",
        "/api/admin/participants/1",
        "/api/admin/analysis",
        "/api/admin/analysis/figure.png",
        "/api/admin/export/1.1",
        "/api/admin/export.zip",
    }
    assert expected <= paths


def test_every_admin_api_path_the_app_serves_is_one_of_the_guarded_routes(
    browser_client: TestClient,
) -> None:
    served = {
        (method.upper(), re.sub(r"\{[^}]+\}", "1", path))
        for path, operations in browser_client.get("/openapi.json").json()["paths"].items()
        if path.startswith("/api/admin")
        for method in operations
    }
    assert served == set(API_ROUTES)


@pytest.mark.parametrize(
    "header",
    [
        None,
        "Bearer wrong-token",
        "Bearer {token}x",
        "Basic {token}",
        "cookie:v1.1.abc",
        "cookie:{token}",
    ],
    ids=["none", "wrong", "longer", "not-bearer", "forged-cookie", "token-as-cookie"],
)
def test_every_admin_api_route_answers_401_without_the_token(
    browser_client: TestClient, admin_token: str, header: str | None
) -> None:
    headers = {}
    if header is not None:
        value = header.format(token=admin_token)
        if value.startswith("cookie:"):
            headers["Cookie"] = f"{ADMIN_COOKIE}={value.removeprefix('cookie:')}"
        else:
            headers["Authorization"] = value
    for method, path in API_ROUTES:
        response = browser_client.request(method, path, headers=headers)
        assert response.status_code == 401, (method, path, response.status_code)
        assert response.headers["www-authenticate"] == "Bearer"
        assert "admin token" in response.json()["detail"]


def test_every_admin_page_sends_a_browser_to_the_sign_in_form(browser_client: TestClient) -> None:
    for method, path in PAGE_ROUTES:
        response = browser_client.request(method, path, headers={"Authorization": "Bearer wrong"})
        assert response.status_code == 303, (method, path)
        assert response.headers["location"].startswith("/admin/login?next=")


def test_a_participant_token_opens_no_admin_route(
    browser_client: TestClient, db: sessionmaker[Session]
) -> None:
    participant = enrol(browser_client, db)
    as_cookie = {"Cookie": f"{ADMIN_COOKIE}={participant.token}"}
    for method, path in API_ROUTES:
        assert browser_client.request(method, path, headers=participant.headers).status_code == 401
        assert browser_client.request(method, path, headers=as_cookie).status_code == 401
    for method, path in PAGE_ROUTES:
        assert browser_client.request(method, path, headers=participant.headers).status_code == 303


def test_the_bearer_token_opens_the_api(browser_client: TestClient, bearer: dict) -> None:
    assert browser_client.get("/api/admin/progress", headers=bearer).status_code == 200


def test_sign_in_with_the_form_sets_a_strict_http_only_cookie(
    browser_client: TestClient, admin_token: str
) -> None:
    response = browser_client.post(
        "/admin/login",
        data={"token": admin_token, "next": "/admin/participants/7"},
        headers=SAME_SITE,
    )
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/participants/7"
    cookie = response.headers["set-cookie"]
    assert cookie.startswith(f"{ADMIN_COOKIE}=")
    assert "httponly" in cookie.lower()
    assert "samesite=strict" in cookie.lower()
    assert admin_token not in cookie, "the cookie must not carry the token itself"
    assert browser_client.get("/api/admin/progress").status_code == 200
    assert browser_client.get("/admin").status_code == 200


def test_sign_out_ends_the_session(browser_client: TestClient, admin_token: str) -> None:
    _sign_in(browser_client, admin_token)
    assert browser_client.get("/admin").status_code == 200
    response = browser_client.post("/admin/logout", headers=SAME_SITE)
    assert response.status_code == 303
    assert response.headers["location"] == "/admin/login"
    assert browser_client.get("/admin").status_code == 303
    assert browser_client.get("/api/admin/progress").status_code == 401


def test_a_copy_of_a_signed_out_cookie_opens_nothing(
    browser_client: TestClient, web_app, admin_token: str
) -> None:
    _sign_in(browser_client, admin_token)
    copied = browser_client.cookies[ADMIN_COOKIE]
    with TestClient(web_app, base_url=BASE_URL, follow_redirects=False) as elsewhere:
        _sign_in(elsewhere, admin_token)  # another browser, its own session
        assert browser_client.post("/admin/logout", headers=SAME_SITE).status_code == 303

        thief = {"Cookie": f"{ADMIN_COOKIE}={copied}"}
        assert browser_client.get("/api/admin/progress", headers=thief).status_code == 401
        assert browser_client.get("/admin", headers=thief).status_code == 303
        # Only the one session ended: the other browser is still signed in.
        assert elsewhere.get("/api/admin/progress").status_code == 200
        # Signing in again opens a new session.
        _sign_in(browser_client, admin_token)
        assert browser_client.get("/api/admin/progress").status_code == 200


def test_the_printed_link_signs_in_and_drops_the_token_from_the_address(
    browser_client: TestClient, admin_token: str
) -> None:
    response = browser_client.get("/admin/login", params={"token": admin_token})
    assert response.status_code == 303
    assert response.headers["location"] == "/admin"
    assert browser_client.get("/admin").status_code == 200


def test_a_wrong_token_shows_the_form_again_with_401(browser_client: TestClient) -> None:
    response = browser_client.post("/admin/login", data={"token": "guess"}, headers=SAME_SITE)
    assert response.status_code == 401
    assert "not right" in response.text
    assert ADMIN_COOKIE not in response.headers.get("set-cookie", "")
    assert browser_client.get("/admin/login", params={"token": "guess"}).status_code == 401
    assert browser_client.get("/admin").status_code == 303


def test_sign_in_never_redirects_to_another_site(
    browser_client: TestClient, admin_token: str
) -> None:
    for target in ("https://evil.example/", "//evil.example/admin", "/api/participants"):
        form = {"token": admin_token, "next": target}
        response = browser_client.post("/admin/login", data=form, headers=SAME_SITE)
        assert response.headers["location"] == "/admin", target


@pytest.mark.parametrize("path", ["/admin/login", "/admin/logout"])
def test_cookie_carrying_posts_from_another_site_are_refused(
    browser_client: TestClient, admin_token: str, path: str
) -> None:
    _sign_in(browser_client, admin_token)
    for headers in ({"Origin": "https://evil.example"}, {"Sec-Fetch-Site": "cross-site"}):
        response = browser_client.post(path, data={"token": admin_token}, headers=headers)
        assert response.status_code == 403, (path, headers)
        assert "cross-site" in response.json()["detail"]
        assert "set-cookie" not in response.headers


def test_another_site_cannot_sign_the_experimenter_out(
    browser_client: TestClient, admin_token: str
) -> None:
    _sign_in(browser_client, admin_token)
    browser_client.post("/admin/logout", headers={"Origin": "https://evil.example"})
    assert browser_client.get("/admin").status_code == 200


def test_sign_in_is_rate_limited_per_client_with_429(
    browser_client: TestClient, admin_token: str
) -> None:
    answers = [
        browser_client.post("/admin/login", data={"token": f"guess-{i}"}, headers=SAME_SITE)
        for i in range(11)
    ]
    assert [a.status_code for a in answers[:10]] == [401] * 10
    assert answers[10].status_code == 429
    assert int(answers[10].headers["retry-after"]) >= 1
    assert "too many sign-in attempts" in answers[10].json()["detail"]
    # Even the right token waits: a guesser must not learn that a guess was right.
    right = browser_client.post("/admin/login", data={"token": admin_token}, headers=SAME_SITE)
    assert right.status_code == 429


def test_no_cache_keeps_the_experimenters_pages_or_data(
    browser_client: TestClient, bearer: dict[str, str]
) -> None:
    for path in (
        "/admin",
        "/admin/analysis",
        "/api/admin/progress",
        "/api/admin/results",
        "/api/admin/export/participants.csv",
        "/api/admin/export.zip",
    ):
        response = browser_client.get(path, headers=bearer)
        assert response.headers.get("cache-control") == "no-store", path
    form = browser_client.get("/admin/login")
    assert form.headers.get("cache-control") == "no-store"
