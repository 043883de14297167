"""The participant's JSON API (issue 3's contract); thin: validate, call a service, answer.

Routes are plain ``def``: FastAPI runs them in its threadpool, so a submission's
simulation never blocks the event loop.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request, Response, status

from app.db import SessionDep, utcnow
from app.design import StudyDesign
from app.models import Participant
from app.rate_limit import RATE_LIMITED, ClientRateLimit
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
    save_draft,
)
from app.services.protocol import current_phase_design, is_guided_now
from app.services.trials import score_points, submit_demonstration
from app.teaching import downsample_rollout, get_skill, target_rollout

PARTICIPANT_COOKIE = "teachlab_participant"
# Long enough to come back to an unfinished study after closing the browser.
COOKIE_MAX_AGE_SECONDS = 30 * 24 * 3600
MAX_FPS = 240

router = APIRouter(prefix="/api", tags=["participant"])


def get_design(request: Request) -> StudyDesign:
    return request.app.state.design


DesignDep = Annotated[StudyDesign, Depends(get_design)]


def _token_from(request: Request) -> str | None:
    scheme, _, credentials = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and credentials.strip():
        return credentials.strip()
    return request.cookies.get(PARTICIPANT_COOKIE)


def current_participant(request: Request, session: SessionDep, design: DesignDep) -> Participant:
    return authenticate(session, _token_from(request), design, utcnow())


ParticipantDep = Annotated[Participant, Depends(current_participant)]

limit_score_checks = ClientRateLimit("score checks", "score_checks_per_minute", _token_from)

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
    responses={409: {"description": "this recruiter id has already started"}},
)
def enrol(
    body: ParticipantCreate,
    request: Request,
    response: Response,
    session: SessionDep,
    design: DesignDep,
) -> ParticipantCreated:
    """Start the study after consent; the token comes back in the body and as a cookie."""
    participant, token = create_participant(
        session,
        design,
        assignment_seed=request.app.state.settings.assignment_seed,
        external_id=body.external_id,
        recruiter_params=body.recruiter_params,
        now=utcnow(),
    )
    response.set_cookie(
        PARTICIPANT_COOKIE,
        token,
        max_age=COOKIE_MAX_AGE_SECONDS,
        path="/",
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
    )
    return ParticipantCreated(
        token=token, phase=participant.current_phase, phases_total=design.phases_total
    )


@router.get("/participants/me", responses=NEEDS_TOKEN)
def my_state(
    participant: ParticipantDep, session: SessionDep, design: DesignDep
) -> ParticipantState:
    """Where the participant is: phase, skill, guidance, the box and the saved sliders."""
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


@router.put(
    "/participants/me/draft",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={**NEEDS_TOKEN, 409: {"description": "not the current phase"}},
)
def put_draft(
    body: DraftRequest, participant: ParticipantDep, session: SessionDep, design: DesignDep
) -> None:
    """Save the sliders' current values so that a reload or a second tab restores them."""
    save_draft(
        session,
        participant,
        design,
        phase=body.phase,
        points=_as_tuples(body.points),
        now=utcnow(),
    )


@router.post(
    "/participants/me/events", status_code=status.HTTP_204_NO_CONTENT, responses=NEEDS_TOKEN
)
def post_event(
    body: ClientEvent, participant: ParticipantDep, session: SessionDep, design: DesignDep
) -> None:
    """Log a page view, focus change, trial display or slider move."""
    record_client_event(
        session,
        participant,
        design,
        kind=body.kind,
        phase=body.phase,
        detail=body.detail,
        now=utcnow(),
    )


@router.post(
    "/participants/me/score",
    dependencies=[Depends(limit_score_checks)],
    responses={
        **NEEDS_TOKEN,
        409: {"description": "the current trial is not guided"},
        **RATE_LIMITED,
    },
)
def check_score(
    body: ScoreRequest, participant: ParticipantDep, session: SessionDep, design: DesignDep
) -> ScoreResponse:
    """100 |det Phibar| of the points; only in a guided trial."""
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
    participant: ParticipantDep,
    session: SessionDep,
    design: DesignDep,
) -> DemonstrationOutcome:
    """Submit the phase's via points (once); the answer says what comes next."""
    outcome = submit_demonstration(
        session,
        participant,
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


@router.get("/skills/{name}/trajectory", responses={404: {"description": "unknown skill"}})
def trajectory(name: str, fps: Annotated[int, Query(ge=1, le=MAX_FPS)] = 60) -> Trajectory:
    """The skill's target behaviour (the 10 kHz rollout) at ``fps`` frames per second."""
    try:
        skill = get_skill(name)
    except KeyError as exc:
        raise NotFound(str(exc.args[0])) from None
    times, q, qd = downsample_rollout(target_rollout(skill), fps)
    return Trajectory(skill=skill.name, fps=fps, times=times.tolist(), q=q.tolist(), qd=qd.tolist())
