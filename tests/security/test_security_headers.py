"""Every response carries the security headers, and no page needs what the policy forbids.

The policy allows scripts and styles only from this site's files, so a page with an
inline script, an inline style or an event-handler attribute would silently stop working
in a browser: the pages are checked for each of those.
"""

from __future__ import annotations

from html.parser import HTMLParser
from urllib.parse import urlsplit

import httpx
import pytest
from browsing import admin_cookie, participant_cookie
from fastapi.testclient import TestClient
from study_client import BASE_URL, BEST, ORDINARY, Enrolled, submit

from app.config import Settings


def policy_of(response: httpx.Response) -> dict[str, set[str]]:
    """The Content-Security-Policy as {directive: sources}."""
    directives = response.headers["content-security-policy"].split(";")
    parsed = {}
    for directive in directives:
        name, *sources = directive.split()
        parsed[name] = set(sources)
    return parsed


def assert_secured(response: httpx.Response) -> None:
    policy = policy_of(response)
    assert policy["default-src"] == {"'self'"}
    assert policy["script-src"] == {"'self'"}
    assert policy["style-src"] == {"'self'"}
    assert policy["frame-ancestors"] == {"'none'"}
    assert policy["base-uri"] == {"'none'"}
    assert policy["form-action"] == {"'self'"}
    assert policy["object-src"] == {"'none'"}
    assert response.headers["x-content-type-options"] == "nosniff"
    assert response.headers["referrer-policy"] in {"same-origin", "no-referrer"}


def test_api_answers_carry_the_headers(client: TestClient, participant: Enrolled) -> None:
    answers = [
        client.get("/api/participants/me", headers=participant.headers),  # 200
        client.get("/api/participants/me"),  # 401
        client.post("/api/participants", json={"consent": False}),  # 422
        client.post(
            "/api/participants/me/score", json={"points": ORDINARY}, headers=participant.headers
        ),  # 409
        client.get("/api/skills/S9/trajectory"),  # 404
        client.get("/api/skills/S1/trajectory?fps=30"),
        client.get("/openapi.json"),
        client.get("/no/such/path"),
    ]
    assert [a.status_code for a in answers] == [200, 401, 422, 409, 404, 200, 200, 404]
    for answer in answers:
        assert_secured(answer)


def test_static_files_carry_the_headers(client: TestClient) -> None:
    for path in ("/static/js/api.js", "/static/css/study.css", "/static/js/missing.js"):
        answer = client.get(path)
        assert answer.status_code == (404 if "missing" in path else 200), path
        assert_secured(answer)


def test_refusals_of_the_middleware_carry_the_headers(
    client: TestClient, participant: Enrolled, settings: Settings
) -> None:
    too_big = client.post(
        "/api/participants/me/events",
        content=b"x" * (settings.max_body_bytes + 1),
        headers={**participant.headers, "content-type": "application/json"},
    )
    cross_site = client.post(
        "/api/participants/me/events",
        json={"kind": "focus", "phase": 1},
        headers={**participant_cookie(participant), "Origin": "https://evil.example"},
    )
    assert (too_big.status_code, cross_site.status_code) == (413, 403)
    assert_secured(too_big)
    assert_secured(cross_site)


def test_https_answers_ask_browsers_to_stay_on_https(web_app) -> None:
    with TestClient(web_app, base_url="https://testserver") as secure:
        assert "max-age=" in secure.get("/").headers["strict-transport-security"]
    with TestClient(web_app, base_url=BASE_URL) as plain:
        assert "strict-transport-security" not in plain.get("/").headers


# The <script type>s a browser runs; any other type (application/json: the participant
# pages' messages) is a data block, never executed, so script-src does not concern it.
SCRIPT_TYPES = frozenset(
    {"", "module", "text/javascript", "application/javascript", "text/ecmascript"}
)


def _runs(script_type: str | None) -> bool:
    return script_type is None or script_type.strip().lower() in SCRIPT_TYPES


class _PageAudit(HTMLParser):
    """Collects what a strict policy blocks: inline scripts and styles, handlers, foreign
    script and style sources."""

    def __init__(self) -> None:
        super().__init__()
        self.problems: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        for name, value in attributes.items():
            if name.startswith("on"):
                self.problems.append(f"<{tag} {name}=...> event handler")
            if name == "style":
                self.problems.append(f"<{tag} style=...> inline style")
            if value and value.strip().lower().startswith("javascript:"):
                self.problems.append(f"<{tag} {name}=javascript:...>")
        if tag == "style":
            self.problems.append("<style> element")
        if tag == "script" and _runs(attributes.get("type")):
            self._in_script = True
            self._check_own(tag, attributes.get("src"))
        if tag == "link" and attributes.get("rel") == "stylesheet":
            self._check_own(tag, attributes.get("href"))

    def _check_own(self, tag: str, url: str | None) -> None:
        if url is None:
            self.problems.append(f"<{tag}> without a source: inline")
        elif urlsplit(url).netloc not in {"", urlsplit(BASE_URL).netloc}:
            self.problems.append(f"<{tag}> from another site: {url}")

    def handle_endtag(self, tag: str) -> None:
        if tag == "script":
            self._in_script = False

    def handle_data(self, data: str) -> None:
        if self._in_script and data.strip():
            self.problems.append("inline script body")


def audit(html: str) -> list[str]:
    parser = _PageAudit()
    parser.feed(html)
    return parser.problems


def test_the_audit_finds_what_the_policy_would_block() -> None:
    page = (
        '<p style="color:red" onclick="go()">x</p><script>alert(1)</script>'
        '<script src="https://cdn.example/x.js"></script><style>p{}</style>'
        '<a href="javascript:go()">y</a>'
    )
    assert audit(page) == [
        "<p style=...> inline style",
        "<p onclick=...> event handler",
        "<script> without a source: inline",
        "inline script body",
        "<script> from another site: https://cdn.example/x.js",
        "<style> element",
        "<a href=javascript:...>",
    ]
    assert audit('<script type="module" src="/static/js/api.js"></script>') == []
    assert audit('<script type="application/json" id="messages">{"a": "b"}</script>') == []
    assert audit('<script type="text/javascript">alert(1)</script>') == [
        "<script> without a source: inline",
        "inline script body",
    ]


@pytest.fixture
def guided_trial(client: TestClient, target_participant: Enrolled) -> Enrolled:
    """A target participant in P3, the guided trial (its page has the score panel)."""
    submit(client, target_participant, 1, ORDINARY)
    submit(client, target_participant, 2, ORDINARY)
    return target_participant


def test_every_page_runs_under_the_policy(
    client: TestClient, guided_trial: Enrolled, participant: Enrolled, settings: Settings
) -> None:
    pages = {
        "consent": client.get("/?PROLIFIC_PID=abc&STUDY_ID=s1"),
        "instructions": client.get("/instructions", headers=participant_cookie(participant)),
        "trial": client.get("/study", headers=participant_cookie(participant)),
        "guided trial": client.get("/study", headers=participant_cookie(guided_trial)),
        "sign-in": client.get("/admin/login"),
        "api docs": client.get("/docs"),  # Swagger UI: served by us, under the same policy
        "dashboard": client.get("/admin", headers=admin_cookie(settings)),
        "analysis": client.get("/admin/analysis", headers=admin_cookie(settings)),
        "participant": client.get(
            f"/admin/participants/{guided_trial.participant_id}", headers=admin_cookie(settings)
        ),
    }
    for phase in range(3, 7):
        submit(client, guided_trial, phase, BEST)
    pages["done"] = client.get("/done", headers=participant_cookie(guided_trial))
    for name, page in pages.items():
        assert page.status_code == 200, name
        assert page.headers["content-type"].startswith("text/html"), name
        assert_secured(page)
        assert audit(page.text) == [], name
    assert "score" in pages["guided trial"].text.lower()
