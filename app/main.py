"""The web application: routers, static files, the body size limit and error handlers.

Bad input never answers 500: validation errors are 422 with a message that names the
field, an oversized body is 413, and every HTTP error has a JSON ``detail``. A database
that cannot serve (gone, locked, full) is 503 with ``Retry-After``, never a 500.
"""

from __future__ import annotations

import gc
import json
from collections.abc import AsyncIterator, Sequence
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.config import Settings, get_settings
from app.db import create_db_engine, utcnow
from app.design import StudyDesign, design_from_settings
from app.request_order import RequestOrder, default_at_once
from app.routes import admin, api, docs, health, media, pages
from app.schemas import ErrorMessage, ValidationProblem
from app.security import install_security
from app.services.admin_auth import install_log_redaction
from app.services.errors import Conflict, InvalidInput, NotAuthenticated, NotFound, ServiceError
from app.services.health import (
    DATABASE_FAULTS,
    RETRY_AFTER_SECONDS,
    DatabaseFaults,
    database_fault,
)
from app.services.science_warmup import prepare_study_science

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"


class BodySizeLimit:
    """Answer 413 to a request body larger than ``max_bytes``, before any route reads it.

    The body is buffered (it is small by construction) so that a chunked upload without a
    Content-Length is limited too.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            await self._refuse(send)
            return
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                # The client went away: let the app see the disconnect.
                await self.app(scope, _replay([message], receive), send)
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await self._refuse(send)
                return
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
        await self.app(scope, _replay([body], receive), send)

    async def _refuse(self, send: Send) -> None:
        content = json.dumps(
            {"detail": f"request body too large: the limit is {self.max_bytes} bytes"}
        ).encode()
        await send(
            {
                "type": "http.response.start",
                "status": 413,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(content)).encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": content})


def _replay(messages: list[Message], then: Receive) -> Receive:
    """Give ``messages`` first, then the client's own (a response that streams, such as a
    static file, waits on it for a disconnect: answering one at once would cut it short)."""
    pending = list(messages)

    async def receive() -> Message:
        if pending:
            return pending.pop(0)
        return await then()

    return receive


# Requests that always read the database (every one checks a token): their success shows
# that it works again. A static file or the consent page would show nothing.
_DATABASE_PATHS = ("/api/participants", "/api/admin")
_WRITING_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


class DatabaseRecovery:
    """Tell :class:`DatabaseFaults` that the database works, from the requests that show it.

    While a fault is recorded, a study request that succeeds ends it: a read ends a
    database that did not answer, a write (2xx to a POST or PUT) any fault.
    """

    def __init__(self, app: ASGIApp, faults: DatabaseFaults) -> None:
        self.app = app
        self.faults = faults

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (
            scope["type"] != "http"
            or self.faults.current is None
            or not scope["path"].startswith(_DATABASE_PATHS)
        ):
            await self.app(scope, receive, send)
            return
        answered: list[int] = []

        async def send_noting_status(message: Message) -> None:
            if message["type"] == "http.response.start":
                answered.append(message["status"])
            await send(message)

        await self.app(scope, receive, send_noting_status)
        if answered and answered[0] < 500:
            wrote = scope["method"] in _WRITING_METHODS and 200 <= answered[0] < 300
            self.faults.worked(wrote=wrote)


async def _database_fault(request: Request, exc: Exception) -> JSONResponse:
    """503 with ``Retry-After`` for a database that cannot serve; the fault is logged once."""
    fault = database_fault(exc)
    if fault is None:
        raise exc  # a bug (a constraint, a bad query): the server error it is
    request.app.state.database_faults.failed(fault)
    return JSONResponse(
        status_code=503,
        content={"detail": fault.detail},
        headers={"Retry-After": str(RETRY_AFTER_SECONDS)},
    )


def _field_name(loc: Sequence[Any]) -> str:
    """``("body", "points", 0, "qd")`` -> ``points[0].qd`` (the request part is dropped)."""
    parts = list(loc)
    if parts and parts[0] in {"body", "query", "path", "header", "cookie"} and len(parts) > 1:
        parts = parts[1:]
    name = ""
    for part in parts:
        name += f"[{part}]" if isinstance(part, int) else (f".{part}" if name else str(part))
    return name or "body"


async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [
        {"field": _field_name(error["loc"]), "message": error["msg"].removeprefix("Value error, ")}
        for error in exc.errors()
    ]
    detail = "; ".join(f"{error['field']}: {error['message']}" for error in errors)
    return JSONResponse(status_code=422, content={"detail": detail, "errors": errors})


async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
    """A browser that asks for a page at an unknown address gets a page that names the
    study's contact; the API, the static files and other clients keep FastAPI's JSON."""
    path = request.url.path
    wants_page = "text/html" in request.headers.get("accept", "")
    if exc.status_code == 404 and wants_page and not path.startswith(("/api/", "/static/")):
        return pages.not_found_page(request)
    return await http_exception_handler(request, exc)


_STATUS_OF: dict[type[ServiceError], int] = {
    NotAuthenticated: 401,
    NotFound: 404,
    Conflict: 409,
}


async def _service_error(_request: Request, exc: ServiceError) -> JSONResponse:
    if isinstance(exc, InvalidInput):
        errors = [{"field": exc.field, "message": exc.reason}]
        return JSONResponse(status_code=422, content={"detail": exc.message, "errors": errors})
    status = next((code for kind, code in _STATUS_OF.items() if isinstance(exc, kind)), 400)
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    return JSONResponse(status_code=status, content={"detail": exc.message}, headers=headers)


# Answers the middleware and FastAPI give for any request with a body, documented on
# every such operation: (status, description).
_BODY_ANSWERS = (
    ("400", "The body is not JSON text (it cannot even be decoded)."),
    ("413", "The body is larger than TEACHLAB_MAX_BODY_BYTES."),
)
_UNAVAILABLE_ANSWER = (
    "503",
    "The database cannot serve now (gone, locked or full); nothing was saved. Try again "
    "after Retry-After seconds.",
)
_CROSS_SITE_ANSWER = (
    "403",
    "A state change with the study's cookie from another site's page (Origin or "
    "Sec-Fetch-Site), refused.",
)
_STATE_CHANGING = {"post", "put", "patch", "delete"}
_REF = "#/components/schemas/{model}"


def _document_common_answers(app: FastAPI) -> None:
    """Make the OpenAPI schema say what the app really answers: the 422 body it sends
    (:class:`ValidationProblem`, in place of FastAPI's default list under ``detail``), and
    the 400, 403 and 413 of the middleware and FastAPI on the operations they concern."""
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = generate()
            api.document_participant_credentials(schema)
            schemas = schema.setdefault("components", {}).setdefault("schemas", {})
            problem = ValidationProblem.model_json_schema(ref_template=_REF)
            schemas.update(problem.pop("$defs", {}))
            schemas["HTTPValidationError"] = problem
            schemas.pop("ValidationError", None)
            schemas["ErrorMessage"] = ErrorMessage.model_json_schema(ref_template=_REF)
            for item in schema["paths"].values():
                for method, operation in item.items():
                    answers = list(_BODY_ANSWERS) if "requestBody" in operation else []
                    if method in _STATE_CHANGING:
                        answers.append(_CROSS_SITE_ANSWER)
                    answers.append(_UNAVAILABLE_ANSWER)
                    for status, description in answers:
                        operation["responses"].setdefault(status, _error_answer(description))
        return app.openapi_schema  # type: ignore[return-value]

    app.openapi = openapi  # type: ignore[method-assign]


def _error_answer(description: str) -> dict[str, Any]:
    content = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorMessage"}}}
    return {"description": description, "content": content}


@asynccontextmanager
async def _prepared_science(app: FastAPI) -> AsyncIterator[None]:
    """Before the first request: the study's optimum searched and its kernels loaded, and
    what the process holds for good kept out of the garbage collector's way."""
    await run_in_threadpool(prepare_study_science, app.state.design)
    freeze_long_lived_objects()
    yield


def freeze_long_lived_objects() -> None:
    """Move every object alive now out of the collector's generations, once a process.

    The modules of numpy, scipy, numba, SQLAlchemy and FastAPI and the warmed-up caches are
    some 200,000 objects that live as long as the server. Each full collection traversed
    them all: under load it paused every request for 150 to 240 ms several times a run
    (bench/load.py), against some 30 ms for the objects requests leave. Garbage is
    collected first so that none is kept; later apps of the process (tests) find the
    objects frozen and skip this. A frozen object that later dies in a reference cycle is
    never freed, which is why this runs once, after the warm-up, and not per request.
    """
    if gc.get_freeze_count() == 0:
        gc.collect()
        gc.freeze()


def create_app(settings: Settings | None = None, design: StudyDesign | None = None) -> FastAPI:
    """The teachlab app for ``settings`` (the environment's when omitted), running
    ``design`` (the settings' study file when omitted; a pilot shortens its delays)."""
    settings = settings or get_settings()
    install_log_redaction()  # the sign-in link's ?token= never reaches the access log
    app = FastAPI(
        title="teachlab",
        summary="Participants teach a simulated pendulum robot by demonstration.",
        # FastAPI's docs pages load Swagger UI and ReDoc from a CDN with an inline script,
        # which the site's policy forbids: app.routes.docs serves /docs from this server.
        docs_url=None,
        redoc_url=None,
        lifespan=_prepared_science,
    )
    app.state.settings = settings
    app.state.clock = utcnow  # what "now" is for the participant API; a test may set it
    app.state.design = design or design_from_settings(settings.study_file)
    app.state.engine = create_db_engine(
        settings.database_url,
        busy_timeout_seconds=settings.sqlite_busy_timeout_seconds,
        synchronous=settings.sqlite_synchronous,
    )
    app.add_exception_handler(RequestValidationError, _validation_error)  # type: ignore[arg-type]
    app.add_exception_handler(ServiceError, _service_error)  # type: ignore[arg-type]
    app.add_exception_handler(StarletteHTTPException, _http_error)  # type: ignore[arg-type]
    app.state.database_faults = DatabaseFaults()
    for fault_type in DATABASE_FAULTS:
        app.add_exception_handler(fault_type, _database_fault)
    app.add_middleware(DatabaseRecovery, faults=app.state.database_faults)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    install_security(app, settings)
    # Outermost: a request that waits its turn has cost nothing yet.
    at_once = settings.participant_requests_at_once or default_at_once(settings.database_url)
    app.add_middleware(RequestOrder, at_once=at_once)
    _document_common_answers(app)
    app.include_router(api.participant_router(app.state.design))
    app.include_router(pages.router)
    app.include_router(media.router)
    app.include_router(admin.router)
    app.include_router(health.router)
    docs.install_api_docs(app)
    app.mount("/static", StaticFiles(directory=STATIC_DIR, check_dir=False), name="static")
    return app
