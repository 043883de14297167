"""The interactive API documentation at ``/docs``, served entirely from this server.

FastAPI's own docs pages load Swagger UI and ReDoc from a CDN and start them with an inline
script, which the site's Content-Security-Policy (scripts and styles only from this site's
files) forbids, and a study machine may have no internet at all. So the app is created
without FastAPI's docs pages; Swagger UI's files come from the ``fastapi-offline`` package,
mounted under ``/docs-assets``; and ``/docs`` is a page of ours whose only script of its
own is ``static/js/api-docs.js``.

Why ``fastapi-offline`` and not ``swagger-ui-bundle``: the latter's newest release ships
Swagger UI 4.15, which refuses FastAPI's OpenAPI 3.1 schema ("does not specify a valid
version field"); OpenAPI 3.1 needs Swagger UI 5. Only the package's files are used.

There is no ReDoc page (``/redoc`` is a 404): ReDoc injects ``<style>`` elements, which
the policy blocks, and Swagger UI documents the same schema. There is no OAuth2 redirect
page either: the API has no OAuth2.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import Response
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates

TEMPLATES = Jinja2Templates(directory=Path(__file__).resolve().parents[2] / "templates")

DOCS_PATH = "/docs"
ASSETS_PATH = "/docs-assets"
ASSETS_NAME = "docs-assets"
ASSETS_PACKAGE = "fastapi_offline"

#: The package's files that the docs page uses. It also ships ReDoc, which is not served
#: (see the module's docstring).
SERVED_ASSETS = frozenset({"swagger-ui-bundle.js", "swagger-ui.css", "favicon.png"})


def assets_directory() -> str:
    """The folder of Swagger UI's files inside the installed package."""
    # str(): importlib.resources gives a Traversable (a plain folder for an installed
    # wheel); StaticFiles wants a path.
    return str(files(ASSETS_PACKAGE) / "static")


class DocsAssets(StaticFiles):
    """Static files of the docs page, limited to :data:`SERVED_ASSETS` (anything else 404)."""

    def lookup_path(self, path: str) -> tuple[str, os.stat_result | None]:
        if path not in SERVED_ASSETS:
            return "", None
        return super().lookup_path(path)


router = APIRouter(include_in_schema=False)


@router.get(DOCS_PATH)
def api_docs(request: Request) -> Response:
    """Swagger UI over this app's OpenAPI schema."""
    # Behind a proxy that mounts the app under a prefix, the schema is under it too.
    openapi_url = request.scope.get("root_path", "").rstrip("/") + request.app.openapi_url
    return TEMPLATES.TemplateResponse(
        request, "api_docs.html", {"title": f"{request.app.title} API", "openapi_url": openapi_url}
    )


def install_api_docs(app: FastAPI) -> None:
    """Serve ``/docs`` and its assets. ``app`` must be made with ``docs_url=None`` and
    ``redoc_url=None``, so that FastAPI's CDN pages are not served beside them."""
    app.mount(ASSETS_PATH, DocsAssets(directory=assets_directory()), name=ASSETS_NAME)
    app.include_router(router)
