"""The API docs at /docs obey the one strict policy and load nothing from another site.

Swagger UI's files are served by this server from an installed package; the page starts
it from a script file of ours. test_security_headers.py checks the page has the strict
policy and nothing inline; the browser test (test_csp_in_browser.py) that Swagger UI really
renders under it; these check what the page loads and what else is served.
"""

from __future__ import annotations

from html.parser import HTMLParser
from urllib.parse import urlsplit

import pytest
from fastapi.testclient import TestClient
from test_security_headers import assert_secured

from app.routes.docs import SERVED_ASSETS


class _Sources(HTMLParser):
    """The scripts, stylesheets and icons a page loads, and the schema it points at."""

    def __init__(self) -> None:
        super().__init__()
        self.scripts: list[str] = []
        self.links: dict[str, str] = {}
        self.openapi_url: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        if tag == "script" and attributes.get("src"):
            self.scripts.append(attributes["src"] or "")
        if tag == "link" and attributes.get("href"):
            self.links[attributes.get("rel") or ""] = attributes["href"] or ""
        if attributes.get("id") == "swagger-ui":
            self.openapi_url = attributes.get("data-openapi-url")


def _sources(html: str) -> _Sources:
    parser = _Sources()
    parser.feed(html)
    return parser


def test_the_docs_page_loads_swagger_ui_from_this_site(client: TestClient) -> None:
    page = _sources(client.get("/docs").text)
    own = {"", urlsplit(str(client.base_url)).netloc}
    loaded = [*page.scripts, *page.links.values()]
    assert all(urlsplit(url).netloc in own for url in loaded), loaded
    # Swagger UI first, then our script that starts it (it needs SwaggerUIBundle defined).
    assert [urlsplit(url).path for url in page.scripts] == [
        "/docs-assets/swagger-ui-bundle.js",
        "/static/js/api-docs.js",
    ]
    assert urlsplit(page.links["stylesheet"]).path == "/docs-assets/swagger-ui.css"
    assert page.openapi_url == "/openapi.json"


@pytest.mark.parametrize(
    ("path", "content_type"),
    [
        ("/docs-assets/swagger-ui-bundle.js", "text/javascript"),
        ("/docs-assets/swagger-ui.css", "text/css"),
        ("/docs-assets/favicon.png", "image/png"),
        ("/static/js/api-docs.js", "text/javascript"),
    ],
)
def test_the_docs_assets_are_served(client: TestClient, path: str, content_type: str) -> None:
    answer = client.get(path)
    assert answer.status_code == 200, path
    assert answer.headers["content-type"].split(";")[0] == content_type
    assert len(answer.content) > 100
    assert_secured(answer)


def test_the_served_assets_are_the_ones_the_page_uses(client: TestClient) -> None:
    page = _sources(client.get("/docs").text)
    used = {
        urlsplit(url).path.removeprefix("/docs-assets/")
        for url in [*page.scripts, *page.links.values()]
        if urlsplit(url).path.startswith("/docs-assets/")
    }
    assert used == SERVED_ASSETS


@pytest.mark.parametrize(
    "path",
    [
        "/redoc",  # ReDoc needs inline <style>: not served
        "/docs/oauth2-redirect",  # no OAuth2 here
        "/docs-assets/redoc.standalone.js",  # in the package, not used by /docs
        "/docs-assets/",
        "/docs-assets/swagger-ui-bundle.js.map",
        "/docs-assets/%2e%2e/core.py",  # the package's code, beside its static folder
    ],
)
def test_nothing_else_of_the_docs_package_is_served(client: TestClient, path: str) -> None:
    answer = client.get(path)
    assert answer.status_code == 404, path
    assert_secured(answer)


def test_the_docs_pages_are_not_api_operations(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    assert not [path for path in paths if path.startswith(("/docs", "/redoc"))]
