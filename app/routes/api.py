"""The participant's JSON API (issue 3's contract); thin: validate, call a service, answer.

Routes are plain ``def``: FastAPI runs them in its threadpool, so a submission's
simulation never blocks the event loop.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request, Response, status
from sqlalchemy.orm import Session

from app.db import SessionDep, begin_reading, utcnow
from app.design import StudyDesign
from app.models import Participant
from app.rate_limit import RATE_LIMITED, ClientRateLimit, EnrolmentRateLimit
from app.schemas import (
    ClientEvent,
    DemonstrationOutcome,
    DemonstrationRequest,
    Domain,
    DraftRequest,
    ErrorMessage,
    ParticipantCreate,
    ParticipantCreated,
    ParticipantState,
    Point,
    ScoreRequest,
    ScoreResponse,
    Trajectory,
)
from app.services.errors import NotFound
from app.services.participants import (
    authenticate,
    create_participant,
    current_draft,
    record_client_event,
    require_token,
    save_draft,
)
from app.services.protocol import current_phase_design, is_guided_now, mark_seen_after_reading
from app.services.trials import score_points, submit_demonstration
from app.teaching import Skill, downsample_rollout, get_skill, target_rollout

PARTICIPANT_COOKIE = "teachlab_participant"
# Long enough to come back to an unfinished study after closing the browser.
COOKIE_MAX_AGE_SECONDS = 30 * 24 * 3600
MAX_FPS = 240

router = APIRouter(prefix="/api", tags=["participant"])


# The dependencies here do no I/O, so they are async and run on the event loop: a plain
# ``def`` dependency would cost every request a hop to the threadpool (see app.db).


async def get_design(request: Request) -> StudyDesign:
    return request.app.state.design


DesignDep = Annotated[StudyDesign, Depends(get_design)]


def _token_from(request: Request) -> str | None:
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and credentials.strip():
        return credentials.strip()
    return request.cookies.get(PARTICIPANT_COOKIE)


async def participant_token(request: Request) -> str:
    """The participant's token from the Bearer header or the cookie, 401 without one.

    Whether it is valid is checked by the route, in the transaction it acts in
    (``authenticate``).
    """
    return require_token(_token_from(request))


async def participant_token_or_none(request: Request) -> str | None:
    return _token_from(request)


TokenDep = Annotated[str, Depends(participant_token)]
MaybeTokenDep = Annotated[str | None, Depends(participant_token_or_none)]

limit_score_checks = ClientRateLimit("score checks", "score_checks_per_minute", _token_from)
# Events and saved drafts share one allowance: both are what a page sends as it is used.
limit_events = ClientRateLimit("events and saved drafts", "events_per_minute", _token_from)
limit_enrolments = EnrolmentRateLimit()


async def limit_enrolment(request: Request, body: ParticipantCreate) -> None:
    """The enrolment limit, which needs the request's enrolment key (FastAPI parses the
    body once for this dependency and the route, whose parameter has the same name)."""
    limit_enrolments.check(request, body.enrolment_key)


NEEDS_TOKEN: dict[int | str, dict[str, Any]] = {
    401: {
        "model": ErrorMessage,
        "description": "no participant token, or a wrong one (Bearer header or cookie)",
    }
}


def _as_tuples(points: list[Point]) -> list[tuple[float, float]]:
    return [(point.q, point.qd) for point in points]


@router.post(
    "/participants",
    status_code=status.HTTP_201_CREATED,
    dependencies=[Depends(limit_enrolment)],
    responses={
        200: {
            "model": ParticipantCreated,
            "description": "a repeat (same enrolment_key) of a consent request whose answer "
            "was lost: the same participant, with a new token",
        },
        409: {"description": "this recruiter id has already started"},
        **RATE_LIMITED,
    },
)
def enrol(
    body: ParticipantCreate,
    request: Request,
    response: Response,
    session: SessionDep,
    design: DesignDep,
) -> ParticipantCreated:
    """Start the study after consent; the token comes back in the body and as a cookie."""
    enrolment = create_participant(
        session,
        design,
        assignment_seed=request.app.state.settings.assignment_seed,
        external_id=body.external_id,
        enrolment_key=body.enrolment_key,
        recruiter_params=body.recruiter_params,
        now=utcnow(),
    )
    if not enrolment.created:
        response.status_code = status.HTTP_200_OK
    response.set_cookie(
        PARTICIPANT_COOKIE,
        enrolment.token,
        max_age=COOKIE_MAX_AGE_SECONDS,
        path="/",
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
    )
    return ParticipantCreated(
        token=enrolment.token,
        phase=enrolment.participant.current_phase,
        phases_total=design.phases_total,
    )


def participant_state(
    session: Session, participant: Participant, design: StudyDesign
) -> ParticipantState:
    """Where ``participant`` is: phase, skill, guidance, the box and the saved sliders."""
    completed = participant.completed_at is not None
    draft = None if completed else current_draft(session, participant)
    code = participant.completion_code if completed else None
    return ParticipantState(
        phase=participant.current_phase,
        phases_total=design.phases_total,
        skill=current_phase_design(participant, design).skill,
        guided=is_guided_now(participant, design),
        completed=completed,
        points_per_trial=design.points_per_trial,
        domain=Domain(q=design.q_range, qd=design.qd_range),
        draft=None if draft is None else [Point(q=q, qd=qd) for q, qd in draft],
        completion_code=code,
        completion_url=None if code is None else design.completion_link(code),
    )


def read_participant_state(
    session: Session, token: str | None, design: StudyDesign
) -> ParticipantState:
    """The state of the participant holding ``token``, read without the write lock."""
    now = utcnow()
    begin_reading(session)
    participant = authenticate(session, token)
    state = participant_state(session, participant, design)
    session.commit()
    mark_seen_after_reading(session, participant, design, now)
    return state


@router.get("/participants/me", responses=NEEDS_TOKEN)
def my_state(token: TokenDep, session: SessionDep, design: DesignDep) -> ParticipantState:
    """Where the participant is: phase, skill, guidance, the box and the saved sliders."""
    return read_participant_state(session, token, design)


@router.put(
    "/participants/me/draft",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=[Depends(limit_events.dependency)],
    responses={**NEEDS_TOKEN, 409: {"description": "not the current phase"}, **RATE_LIMITED},
)
def put_draft(body: DraftRequest, token: TokenDep, session: SessionDep, design: DesignDep) -> None:
    """Save the sliders' current values so that a reload or a second tab restores them."""
    save_draft(
        session,
        authenticate(session, token),
        design,
        phase=body.phase,
        points=_as_tuples(body.points),
        now=utcnow(),
    )


@router.post(
    "/participants/me/events",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=[Depends(limit_events.dependency)],
    responses={**NEEDS_TOKEN, **RATE_LIMITED},
)
def post_event(
    body: ClientEvent, request: Request, token: TokenDep, session: SessionDep, design: DesignDep
) -> None:
    """Log a page view, focus change, trial display or slider move."""
    record_client_event(
        session,
        authenticate(session, token),
        design,
        kind=body.kind,
        phase=body.phase,
        detail=body.detail,
        max_detail_bytes=request.app.state.settings.max_event_detail_bytes,
        now=utcnow(),
    )


@router.post(
    "/participants/me/score",
    dependencies=[Depends(limit_score_checks.dependency)],
    responses={
        **NEEDS_TOKEN,
        409: {"description": "the current trial is not guided"},
        **RATE_LIMITED,
    },
)
def check_score(
    body: ScoreRequest, token: TokenDep, session: SessionDep, design: DesignDep
) -> ScoreResponse:
    """100 |det Phibar| of the points; only in a guided trial."""
    participant = authenticate(session, token)
    score = score_points(session, participant, design, _as_tuples(body.points), utcnow())
    return ScoreResponse(score=score)


@router.post(
    "/participants/me/demonstrations",
    status_code=status.HTTP_201_CREATED,
    responses={
        **NEEDS_TOKEN,
        200: {"model": DemonstrationOutcome, "description": "a repeat of a submitted phase"},
        409: {"description": "not the current phase, or the study is completed"},
    },
)
def submit(
    body: DemonstrationRequest,
    response: Response,
    token: TokenDep,
    session: SessionDep,
    design: DesignDep,
) -> DemonstrationOutcome:
    """Submit the phase's via points (once); the answer says what comes next."""
    begin_reading(session)
    outcome = submit_demonstration(
        session,
        authenticate(session, token),
        design,
        phase=body.phase,
        points=_as_tuples(body.points),
        now=utcnow(),
    )
    if not outcome.created:
        response.status_code = status.HTTP_200_OK
    return DemonstrationOutcome(
        next_phase=outcome.next_phase,
        completed=outcome.completed,
        completion_code=outcome.completion_code,
    )


# The target behaviour never changes while the server runs: browsers may keep it for an
# hour, and the server builds each (skill, fps) answer once.
TRAJECTORY_CACHE_CONTROL = "public, max-age=3600"


@lru_cache(maxsize=64)
def _trajectory_json(skill: Skill, fps: int) -> bytes:
    times, q, qd = downsample_rollout(target_rollout(skill), fps)
    trajectory = Trajectory(
        skill=skill.name, fps=fps, times=times.tolist(), q=q.tolist(), qd=qd.tolist()
    )
    return trajectory.model_dump_json().encode()


@router.get(
    "/skills/{name}/trajectory",
    response_model=Trajectory,
    responses={404: {"description": "unknown skill"}},
)
def trajectory(name: str, fps: Annotated[int, Query(ge=1, le=MAX_FPS)] = 60) -> Response:
    """The skill's target behaviour (the 10 kHz rollout) at ``fps`` frames per second."""
    try:
        skill = get_skill(name)
    except KeyError as exc:
        raise NotFound(str(exc.args[0])) from None
    return Response(
        _trajectory_json(skill, fps),
        media_type="application/json",
        headers={"Cache-Control": TRAJECTORY_CACHE_CONTROL},
    )
