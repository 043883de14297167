"""The experimenter's side: sign-in, the live dashboard, a participant's page, the JSON API.

Every ``/admin...`` page and ``/api/admin/...`` endpoint needs the admin token, either as
``Authorization: Bearer <token>`` or as the session cookie that signing in sets. Without
it the API answers 401 and a page redirects to the sign-in form. A participant's token is
a different secret and opens nothing here.

Requests that change state with the cookie (signing out, starting a preview) must come from
this site's own pages: besides SameSite=Strict, ``app.security.CrossSiteGuard`` refuses them
when their ``Origin`` is another site's, so no other page can post a form here as the
experimenter.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal
from urllib.parse import quote

from fastapi import APIRouter, Depends, Form, HTTPException, Query, Request, Security, status
from fastapi import Path as UrlPath
from fastapi.responses import RedirectResponse, Response, StreamingResponse
from fastapi.security import APIKeyCookie, HTTPBearer
from fastapi.templating import Jinja2Templates

from app.analysis import StudyAnalysis
from app.analysis.report import (
    analysis_json,
    compared_measures,
    learning_curve_tables,
    report_tables,
)
from app.config import Settings
from app.db import SessionDep, begin_reading, utcnow
from app.rate_limit import ClientRateLimit
from app.routes.api import DesignDep, set_participant_cookie
from app.schemas import ErrorMessage
from app.schemas_admin import Analysis, ParticipantDetail, Progress, Results
from app.services import dashboard, dashboard_notes
from app.services.admin_auth import (
    ADMIN_COOKIE,
    SESSION_MAX_AGE_SECONDS,
    AdminToken,
    load_admin_token,
)
from app.services.admin_sessions import end_session, session_ended
from app.services.export import MEDIA_TYPES, TABLES, UnknownTable, iter_table, iter_zip
from app.services.previews import start_preview
from app.services.return_visits import return_links_csv, return_visit_rows

TEMPLATES = Jinja2Templates(directory=Path(__file__).resolve().parents[2] / "templates")

#: How often the dashboard polls its JSON, in seconds.
DASHBOARD_REFRESH_SECONDS = 3

# Recruiters fill these placeholders into the study link (Prolific's syntax).
PROLIFIC_QUERY = (
    "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
)

AuthMethod = Literal["bearer", "cookie"]


def _refusal(description: str) -> dict[str, Any]:
    return {"model": ErrorMessage, "description": description}


_UNAUTHORISED: dict[int | str, dict[str, Any]] = {
    401: _refusal("No admin token, or a wrong one (Bearer header or session cookie).")
}
# The two ways to send the admin token, named in the schema; reading them is
# authentication()'s job (shared with the pages), so these declare and do not check.
ADMIN_CREDENTIALS = [
    Security(
        HTTPBearer(
            scheme_name="AdminToken",
            description="TEACHLAB_ADMIN_TOKEN, or the generated teachlab-admin-token.",
            auto_error=False,
        )
    ),
    Security(
        APIKeyCookie(
            name=ADMIN_COOKIE,
            scheme_name="AdminSession",
            description="The session cookie that signing in at /admin/login sets (browsers).",
            auto_error=False,
        )
    ),
]


def _settings(request: Request) -> Settings:
    return request.app.state.settings


def _admin_token(request: Request) -> AdminToken:
    return load_admin_token(_settings(request))


TokenDep = Annotated[AdminToken, Depends(_admin_token)]
# A larger number than an id can be is a 422, not a 500 from the database driver.
ParticipantId = Annotated[int, UrlPath(ge=1, le=dashboard.MAX_ID)]


def _bearer(request: Request) -> str | None:
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    return credentials.strip() if scheme.lower() == "bearer" else None


def authentication(request: Request, token: AdminToken) -> AuthMethod | None:
    """How the request proves it is the experimenter's, or None when it does not."""
    if token.matches(_bearer(request)):
        return "bearer"
    session_id = token.session_id_of(request.cookies.get(ADMIN_COOKIE))
    if session_id is not None and not session_ended(request.app.state.engine, session_id):
        return "cookie"
    return None


def require_admin_api(request: Request, token: TokenDep) -> AuthMethod:
    """401 with a JSON ``detail`` unless the request carries the admin token."""
    method = authentication(request, token)
    if method is None:
        offered = _bearer(request) is not None or ADMIN_COOKIE in request.cookies
        reason = "wrong admin token" if offered else "admin token required"
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            detail=f"{reason}: send 'Authorization: Bearer <admin token>' or sign in at "
            "/admin/login",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return method


def require_admin_page(request: Request, token: TokenDep) -> AuthMethod:
    """Send a browser without the admin session to the sign-in form, then back here."""
    method = authentication(request, token)
    if method is None:
        target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
        raise HTTPException(
            status.HTTP_303_SEE_OTHER,
            detail="sign in first",
            headers={"Location": f"/admin/login?next={quote(target, safe='')}"},
        )
    return method


limit_sign_in = ClientRateLimit("sign-in attempts", "sign_in_attempts_per_minute")


def _safe_next(target: str | None) -> str:
    # Only a path on this site's admin side, never another host (no open redirect).
    if target and target.startswith("/admin") and not target.startswith("//"):
        return target
    return "/admin"


def _signed_in(request: Request, token: AdminToken, target: str) -> RedirectResponse:
    response = RedirectResponse(_safe_next(target), status_code=status.HTTP_303_SEE_OTHER)
    response.set_cookie(
        ADMIN_COOKIE,
        token.issue_session(),
        max_age=SESSION_MAX_AGE_SECONDS,
        path="/",
        secure=request.url.scheme == "https",
        httponly=True,
        samesite="strict",
    )
    return response


#: The experimenter's pages and data hold participants' records: no cache may keep them.
NO_STORE = {"Cache-Control": "no-store"}


def _page(
    request: Request,
    name: str,
    context: dict[str, Any],
    status_code: int = 200,
    headers: Mapping[str, str] | None = None,
) -> Response:
    return TEMPLATES.TemplateResponse(
        request,
        f"admin/{name}",
        context,
        status_code=status_code,
        headers={**NO_STORE, **(headers or {})},
    )


def _no_store(response: Response) -> None:
    response.headers.update(NO_STORE)


def _login_form(
    request: Request,
    target: str,
    error: str | None = None,
    status_code: int = 200,
    headers: Mapping[str, str] | None = None,
) -> Response:
    context = {"next": _safe_next(target), "error": error}
    return _page(request, "login.html", context, status_code, headers)


def prefers_html(accept: str) -> bool:
    """Whether an ``Accept`` header asks for a page rather than JSON.

    A browser's navigation or form submission lists ``text/html``; an API client sends
    ``application/json`` or ``*/*`` (the default of curl, httpx, requests), which is not
    taken as asking for a page.
    """
    quality: dict[str, float] = {}
    for item in accept.split(","):
        media, *parameters = (part.strip() for part in item.split(";"))
        weight = 1.0
        for parameter in parameters:
            name, _, value = parameter.partition("=")
            if name.strip().lower() == "q":
                try:
                    weight = float(value)
                except ValueError:
                    weight = 0.0  # a malformed weight asks for nothing
        media = media.lower()
        quality[media] = max(weight, quality.get(media, 0.0))
    html = max(quality.get("text/html", 0.0), quality.get("application/xhtml+xml", 0.0))
    return html > 0 and html >= quality.get("application/json", 0.0)


def _count_sign_in(request: Request, target: str) -> Response | None:
    """Count a sign-in attempt against the client's allowance.

    None when the attempt may go ahead. A browser beyond its allowance gets the sign-in
    form again, 429 with ``Retry-After`` and a message saying how long to wait (a raw JSON
    429 would be all it showed); an API client gets ``app.rate_limit``'s JSON 429.
    """
    try:
        limit_sign_in(request)
    except HTTPException as refusal:
        browser = prefers_html(request.headers.get("accept", ""))
        if refusal.status_code != status.HTTP_429_TOO_MANY_REQUESTS or not browser:
            raise
        headers = refusal.headers or {}
        seconds = headers.get("Retry-After", "60")
        allowance = limit_sign_in.allowance(_settings(request))
        message = (
            f"Too many sign-in attempts from this address (at most {allowance} a minute): "
            f"try again in {seconds} s."
        )
        return _login_form(request, target, message, refusal.status_code, headers)
    return None


pages = APIRouter(prefix="/admin", include_in_schema=False)


@pages.get("/login")
def login_page(
    request: Request,
    token: TokenDep,
    candidate: Annotated[str | None, Query(alias="token")] = None,
    next: str | None = None,
) -> Response:
    """The sign-in form; with ``?token=...`` (the printed link) it signs the browser in."""
    if candidate is None:
        if authentication(request, token) is not None:
            return RedirectResponse(_safe_next(next), status_code=status.HTTP_303_SEE_OTHER)
        return _login_form(request, next or "/admin")
    refused = _count_sign_in(request, next or "/admin")
    if refused is not None:
        return refused
    if token.matches(candidate):
        return _signed_in(request, token, next or "/admin")
    return _login_form(request, next or "/admin", "That token is not right.", 401)


@pages.post("/login")
def login(
    request: Request,
    token: TokenDep,
    candidate: Annotated[str, Form(alias="token")] = "",
    next: Annotated[str, Form()] = "/admin",
) -> Response:
    """Exchange the admin token for the session cookie."""
    refused = _count_sign_in(request, next)
    if refused is not None:
        return refused
    if token.matches(candidate.strip()):
        return _signed_in(request, token, next)
    return _login_form(request, next, "That token is not right.", 401)


@pages.post("/logout")
def logout(request: Request, token: TokenDep, session: SessionDep) -> Response:
    """Sign out: the session ends on the server, and the browser forgets its cookie."""
    session_id = token.session_id_of(request.cookies.get(ADMIN_COOKIE))
    if session_id is not None:
        end_session(session, session_id, utcnow())
        session.commit()
    response = RedirectResponse("/admin/login", status_code=status.HTTP_303_SEE_OTHER)
    response.delete_cookie(ADMIN_COOKIE, path="/", httponly=True, samesite="strict")
    return response


def _public_base(request: Request) -> str:
    return (_settings(request).public_url or str(request.base_url)).rstrip("/")


def study_links(request: Request) -> dict[str, str]:
    """The link to give participants: plain, with Prolific's parameters, with any id."""
    base = _public_base(request)
    return {
        "Plain": f"{base}/",
        "Prolific": f"{base}/?{PROLIFIC_QUERY}",
        "Own ids": f"{base}/?participant=PARTICIPANT_ID",
    }


@pages.get("", dependencies=[Depends(require_admin_page)])
def dashboard_page(request: Request, design: DesignDep, session: SessionDep) -> Response:
    """The live dashboard (its numbers come from the JSON endpoints, polled)."""
    returns = None
    if design.sessions:
        returns = return_visit_rows(session, request.app.state.clock(), _public_base(request))
    return _page(
        request,
        "dashboard.html",
        {
            "design": design,
            "design_note": dashboard_notes.design_note(design),
            "index_not_reported": dashboard_notes.index_not_reported(design),
            "index_empty_text": dashboard_notes.index_chart_empty_text(design),
            "index_caption": dashboard_notes.index_chart_caption(design),
            "links": study_links(request),
            "refresh_seconds": DASHBOARD_REFRESH_SECONDS,
            "return_visits": returns,
        },
    )


@pages.post("/previews", dependencies=[Depends(require_admin_page)])
def preview(
    request: Request,
    session: SessionDep,
    design: DesignDep,
    group: Annotated[str, Form(max_length=32)],
) -> Response:
    """Walk the study as a participant of ``group`` would, in this browser (a preview)."""
    enrolment = start_preview(session, design, group=group, now=utcnow())
    response = RedirectResponse("/", status_code=status.HTTP_303_SEE_OTHER)
    set_participant_cookie(request, response, enrolment.token)
    _no_store(response)
    return response


@pages.get("/find", dependencies=[Depends(require_admin_page)])
def find_participant(
    session: SessionDep, q: Annotated[str, Query(min_length=1, max_length=128)]
) -> Response:
    """Open a participant's page by their recruiter id (e.g. PROLIFIC_PID) or number."""
    participant_id = dashboard.find_participant(session, q)
    if participant_id is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no participant with id or number {q!r}")
    return RedirectResponse(
        f"/admin/participants/{participant_id}", status_code=status.HTTP_303_SEE_OTHER
    )


@pages.get("/participants/{participant_id}", dependencies=[Depends(require_admin_page)])
def participant_page(
    request: Request, participant_id: ParticipantId, session: SessionDep, design: DesignDep
) -> Response:
    """One participant: submissions, every score check in order, timings, events."""
    now = request.app.state.clock()
    detail = dashboard.participant_detail(session, design, participant_id, now)
    if detail is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no participant {participant_id}")
    return _page(request, "participant.html", {"design": design, "detail": detail})


api = APIRouter(
    prefix="/api/admin",
    tags=["admin"],
    dependencies=[*ADMIN_CREDENTIALS, Depends(require_admin_api), Depends(_no_store)],
    responses=_UNAUTHORISED,
)


@api.get("/progress", response_model=Progress)
def progress(request: Request, session: SessionDep, design: DesignDep) -> dashboard.Progress:
    """Participants by group and phase: completed, active, dropped out (with sessions:
    waiting, overdue, closed), recent activity."""
    begin_reading(session)  # the dashboard polls: never queue for the participants' writes
    return dashboard.progress(session, design, request.app.state.clock())


# Unset: an entry's trial, written only in a phase of several trials (results_json).
@api.get("/results", response_model=Results, response_model_exclude_unset=True)
def results(session: SessionDep, design: DesignDep) -> dict[str, Any]:
    """|det Phibar| and E_RMSE so far: n, mean, sd per group and phase (per trial in a phase
    of several)."""
    begin_reading(session)
    return dashboard.results_json(dashboard.results(session, design))


@api.get(
    "/participants/{participant_id}",
    response_model=ParticipantDetail,
    responses={404: _refusal("No such id.")},
)
def participant(
    request: Request, participant_id: ParticipantId, session: SessionDep, design: DesignDep
) -> dict[str, Any]:
    """A participant's record, submissions, score checks in order, timings and events."""
    now = request.app.state.clock()
    detail = dashboard.participant_detail(session, design, participant_id, now)
    if detail is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no participant {participant_id}")
    return detail


def _analysis(session: SessionDep, design: DesignDep) -> StudyAnalysis:
    analysis = dashboard.live_analysis(session, design)
    if analysis is None:
        raise HTTPException(
            status.HTTP_409_CONFLICT, "nothing to analyse yet: no participant has submitted"
        )
    return analysis


AnalysisDep = Annotated[StudyAnalysis, Depends(_analysis)]
# Any other name is a 404 (a table that does not exist), so it is not a pydantic Literal.
TableName = Annotated[str, UrlPath(description="a table", json_schema_extra={"enum": list(TABLES)})]
_NOTHING_YET: dict[int | str, dict[str, Any]] = {
    409: _refusal("No submission yet, so nothing to analyse.")
}
_BINARY = {"schema": {"type": "string", "format": "binary"}}
_TEXT = {"schema": {"type": "string"}}


# Unset: a contrast's trial keys, written only where a trial is not 1 (analysis_json).
@api.get(
    "/analysis", response_model=Analysis, response_model_exclude_unset=True, responses=_NOTHING_YET
)
def analysis(study: AnalysisDep) -> dict[str, Any]:
    """SPEC section 5 over the live data: per-phase summaries, baselines, comparisons."""
    return analysis_json(study)


@api.get(
    "/analysis/figure.png",
    response_class=Response,
    responses={
        200: {"description": "The figure.", "content": {"image/png": _BINARY}},
        409: _refusal("No submission yet, or no comparison to plot (no guided phase)."),
    },
)
def analysis_figure(study: AnalysisDep) -> Response:
    """The paper's figure (mean change +- sd per group, stars) as PNG."""
    if not study.comparisons:
        raise HTTPException(
            status.HTTP_409_CONFLICT, "the study has no comparisons to plot (no guided phase)"
        )
    # Imported here: matplotlib takes seconds to import and only this route draws.
    from app.analysis.figures import comparison_figure_png

    return Response(
        comparison_figure_png(study),
        media_type="image/png",
        headers=NO_STORE,
    )


@api.get(
    "/analysis/learning-curves.png",
    response_class=Response,
    responses={
        200: {"description": "The learning curves.", "content": {"image/png": _BINARY}},
        409: _refusal("No submission yet, or no phase of several trials with data to draw."),
    },
)
def learning_curves_figure(study: AnalysisDep) -> Response:
    """Each measure by trial of every phase of several trials (mean line, sd band) as PNG."""
    if not study.learning_curves:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            "no learning curve to draw: no phase of several trials has a submission",
        )
    # Imported here: matplotlib takes seconds to import and only this route draws.
    from app.analysis.figures import learning_curve_figure_png

    return Response(learning_curve_figure_png(study), media_type="image/png", headers=NO_STORE)


IncludePreviews = Annotated[
    bool,
    Query(
        description="Also export the experimenter's previews (marked in participants.preview); "
        "left out by default."
    ),
]


@api.get(
    "/return-visits.csv",
    response_class=Response,
    responses={200: {"description": "The return links to send.", "content": {"text/csv": _TEXT}}},
)
def return_links(request: Request, session: SessionDep) -> Response:
    """Who is expected back (waiting, due, overdue) per session, with their return links."""
    rows = return_visit_rows(session, request.app.state.clock(), _public_base(request))
    return Response(
        return_links_csv(rows),
        media_type=MEDIA_TYPES["csv"],
        headers=_attachment("return-visits.csv"),
    )


def _attachment(filename: str) -> dict[str, str]:
    return {
        "Content-Disposition": f'attachment; filename="{filename}"',
        "Cache-Control": "no-store",
    }


@api.get(
    "/export/{table}.{file_format}",
    response_class=StreamingResponse,
    responses={
        200: {
            "description": "The table, streamed as an attachment.",
            "content": {MEDIA_TYPES["csv"]: _TEXT, MEDIA_TYPES["json"]: {"schema": {}}},
        },
        404: _refusal("No such table."),
    },
)
def export_table(
    request: Request,
    table: TableName,
    file_format: Literal["csv", "json"],
    design: DesignDep,
    include_previews: IncludePreviews = False,
) -> StreamingResponse:
    """One table (participants, submissions, events, summary) as CSV or JSON, streamed."""
    try:
        chunks = iter_table(
            request.app.state.engine,
            table,
            file_format,
            design,
            include_previews=include_previews,
            as_of=request.app.state.clock(),
        )
    except UnknownTable as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    return StreamingResponse(
        chunks, media_type=MEDIA_TYPES[file_format], headers=_attachment(f"{table}.{file_format}")
    )


@api.get(
    "/export.zip",
    response_class=StreamingResponse,
    responses={
        200: {
            "description": "Every table and codebook.md, streamed as an attachment.",
            "content": {MEDIA_TYPES["zip"]: _BINARY},
        }
    },
)
def export_zip(
    request: Request, design: DesignDep, include_previews: IncludePreviews = False
) -> StreamingResponse:
    """Every table as CSV and JSON with codebook.md, in one zip, streamed."""
    stamp = utcnow().strftime("%Y%m%dT%H%M%SZ")
    return StreamingResponse(
        iter_zip(
            request.app.state.engine,
            design,
            include_previews=include_previews,
            as_of=request.app.state.clock(),
        ),
        media_type=MEDIA_TYPES["zip"],
        headers=_attachment(f"teachlab-export-{stamp}.zip"),
    )


@pages.get("/analysis", dependencies=[Depends(require_admin_page)])
def analysis_page(request: Request, session: SessionDep, design: DesignDep) -> Response:
    """The report of the live data: its tables, interactive charts of the comparisons and of
    the learning curves (each with its table as the text alternative), and the figures."""
    study = dashboard.live_analysis(session, design)
    decade_measures = design.robot_model.decade_measures
    return _page(
        request,
        "analysis.html",
        {
            "design": design,
            "tables": (
                report_tables(study, decade_measures, with_learning_curves=False)
                if study is not None
                else ()
            ),
            "has_figure": study is not None and bool(study.comparisons),
            "measures": compared_measures(study) if study is not None else (),
            "curves": learning_curve_tables(study, decade_measures) if study is not None else (),
        },
    )


router = APIRouter()
router.include_router(pages)
router.include_router(api)
