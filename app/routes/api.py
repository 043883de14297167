"""The participant's JSON API (issue 3's contract); thin: validate, call a service, answer.

The routes are made for the study design (:func:`participant_router`) because their bodies
are: the number of points, the box and the phases come from the study file, and the
OpenAPI schema states them exactly (``app.schemas.request_bodies``). Each response the
server can give is documented with its body, and links lead from the enrolment to the
participant's own endpoints with the token it returns, so that a client (or schemathesis)
can follow a participant through the study from the schema alone.

Routes are plain ``def``: FastAPI runs them in its threadpool, so a submission's
simulation never blocks the event loop.
"""

# No ``from __future__ import annotations`` here: the routes' body types are made at run
# time (per design) and FastAPI must see them as types, not as names to look up.

import json
from collections import OrderedDict
from collections.abc import Callable
from datetime import datetime, timedelta
from functools import lru_cache
from typing import Annotated, Any, cast

from fastapi import APIRouter, Depends, Query, Request, Response, status
from fastapi import Path as UrlPath
from fastapi.encoders import jsonable_encoder
from fastapi.routing import APIRoute
from fastapi.security import APIKeyCookie, HTTPBearer
from fastapi.security.base import SecurityBase
from pydantic import BaseModel
from pydantic_core import to_json
from sqlalchemy.orm import Session

from app.db import SessionDep, begin_durable, begin_reading, utcnow
from app.design import Outcome, StudyDesign
from app.models import Participant
from app.rate_limit import RATE_LIMITED, ClientRateLimit, EnrolmentRateLimit
from app.request_order import WAITED_SECONDS
from app.schemas import (
    ArmAction,
    ClientEventFields,
    ClosedStep,
    DemonstrationOutcome,
    ErrorMessage,
    OptimalActionFields,
    ParticipantCreate,
    ParticipantCreated,
    ParticipantState,
    PhasePointsBody,
    PointsBody,
    QuestionnaireAnswersRequest,
    QuestionnaireStep,
    QuestionnaireSubmitted,
    ReplayContinuedResponse,
    ReplayStep,
    ReturnRequest,
    RobotDescription,
    ScoreResponse,
    Trajectory,
    TrialStep,
    ViaPointFields,
    WaitStep,
    learnt_movement_model,
    request_bodies,
    trajectory_model,
)
from app.services.actions import reveal_optimal_action
from app.services.errors import Conflict, NotFound
from app.services.participants import (
    NO_SAVED_SLIDERS,
    authenticate,
    create_participant,
    current_sliders,
    record_client_event,
    require_token,
    return_with_key,
    save_draft,
)
from app.services.protocol import (
    current_phase_design,
    feedback_now,
    is_guided_now,
    mark_seen_after_reading,
)
from app.services.questionnaires import (
    answers_draft,
    pending_questionnaire,
    save_answers_draft,
    submit_questionnaire,
)
from app.services.replay import (
    LearntMovement,
    continue_after_replay,
    learnt_movement,
    pending_replay,
)
from app.services.sessions import SessionState, session_state, start_due_session
from app.services.trials import score_points, submit_demonstration
from app.services.visit_calendar import CALENDAR_MEDIA_TYPE, return_calendar
from app.teaching import Rollout, Skill, downsample_rollout, target_rollout
from app.teaching.pendulum import frame_indices

PARTICIPANT_COOKIE = "teachlab_participant"
# Long enough to come back to an unfinished study after closing the browser.
COOKIE_MAX_AGE_SECONDS = 30 * 24 * 3600
MAX_FPS = 240

# The dependencies here do no I/O, so they are async and run on the event loop: a plain
# ``def`` dependency would cost every request a hop to the threadpool (see app.db).


async def get_design(request: Request) -> StudyDesign:
    return request.app.state.design


DesignDep = Annotated[StudyDesign, Depends(get_design)]

Clock = Callable[[], datetime]


async def request_time(request: Request) -> datetime:
    """When the request reached the server, by the app's clock (``app.state.clock``, UTC;
    a test sets it, none waits): now, less the time it waited its turn
    (:mod:`app.request_order`), so that an event is stamped when the participant acted."""
    clock: Clock = request.app.state.clock
    waited = request.scope.get("state", {}).get(WAITED_SECONDS, 0.0)
    return clock() - timedelta(seconds=waited) if waited else clock()


NowDep = Annotated[datetime, Depends(request_time)]


def set_participant_cookie(request: Request, response: Response, token: str) -> None:
    """Hand the browser the participant's token as the cookie the pages and the API read."""
    response.set_cookie(
        PARTICIPANT_COOKIE,
        token,
        max_age=COOKIE_MAX_AGE_SECONDS,
        path="/",
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
    )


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

# The two ways to send the token, as the schema names them. Reading them is _token_from's
# job (shared with the pages and the rate limit), so they are declared to the schema only
# (ParticipantRoute, document_participant_credentials): as dependencies of every route
# they would cost each participant request two steps of FastAPI's dependency solving.
_PARTICIPANT_SCHEMES: tuple[SecurityBase, ...] = (
    HTTPBearer(
        scheme_name="ParticipantToken",
        description="The token from POST /api/participants.",
    ),
    APIKeyCookie(
        name=PARTICIPANT_COOKIE,
        scheme_name="ParticipantCookie",
        description="The same token as the cookie the enrolment sets (browsers).",
    ),
)
# Either credential will do: one requirement each.
PARTICIPANT_SECURITY: list[dict[str, list[str]]] = [
    {scheme.scheme_name: []} for scheme in _PARTICIPANT_SCHEMES
]


class ParticipantRoute(APIRoute):
    """A route of the participant's own API: its operation in the schema says that it takes
    the participant's token (:data:`PARTICIPANT_SECURITY`)."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        kwargs["openapi_extra"] = {
            "security": [dict(requirement) for requirement in PARTICIPANT_SECURITY],
            **(kwargs.get("openapi_extra") or {}),
        }
        super().__init__(path, endpoint, **kwargs)


def document_participant_credentials(schema: dict[str, Any]) -> None:
    """Add the participant's credentials to the security schemes of an OpenAPI ``schema``,
    as FastAPI writes those of a security dependency."""
    schemes = schema.setdefault("components", {}).setdefault("securitySchemes", {})
    for scheme in _PARTICIPANT_SCHEMES:
        schemes[scheme.scheme_name] = jsonable_encoder(
            scheme.model, by_alias=True, exclude_none=True
        )


limit_score_checks = ClientRateLimit("score checks", "score_checks_per_minute", _token_from)
# Events and saved drafts share one allowance: both are what a page sends as it is used.
limit_events = ClientRateLimit("events and saved drafts", "events_per_minute", _token_from)
limit_enrolments = EnrolmentRateLimit()


def _refusal(description: str) -> dict[str, Any]:
    return {"model": ErrorMessage, "description": description}


NEEDS_TOKEN: dict[int | str, dict[str, Any]] = {
    401: _refusal("no participant token, or a wrong one (Bearer header or cookie)")
}

# OpenAPI links: the token and phase an answer gives, put where the next request needs
# them. A client that follows them walks a participant through the study.
_WITH_TOKEN = {"header.Authorization": "Bearer {$response.body#/token}"}
_ENROLMENT_LINKS = {
    "state": {"operationId": "my_state", "parameters": _WITH_TOKEN},
    "draft": {
        "operationId": "save_draft",
        "parameters": _WITH_TOKEN,
        "requestBody": {"phase": "$response.body#/phase"},
    },
    "event": {
        "operationId": "log_event",
        "parameters": _WITH_TOKEN,
        "requestBody": {"phase": "$response.body#/phase"},
    },
    "score": {"operationId": "check_score", "parameters": _WITH_TOKEN},
    "demonstration": {
        "operationId": "submit_demonstration",
        "parameters": _WITH_TOKEN,
        "requestBody": {"phase": "$response.body#/phase"},
    },
}
# The token stays the one the enrolment gave (a link cannot name the request's header).
_NEXT_PHASE_LINKS = {
    "state": {"operationId": "my_state"},
    "next_phase": {
        "operationId": "submit_demonstration",
        "requestBody": {"phase": "$response.body#/next_phase"},
    },
}


def _as_tuples(points: list[ViaPointFields], design: StudyDesign) -> list[tuple[float, ...]]:
    """The points' coordinates in the robot's order, as the services take them."""
    names = design.coordinate_names
    return [point.coordinates(names) for point in points]


def _points_or_none(
    points: list[ViaPointFields] | None, design: StudyDesign
) -> list[tuple[float, ...]] | None:
    return None if points is None else _as_tuples(points, design)


def _action_row(action: float | ArmAction) -> list[float]:
    """An action of the API (a number, or the arm's ``{"fx", "fy"}``) as the services'
    row of the robot's outputs."""
    if isinstance(action, ArmAction):
        return [action.fx, action.fy]
    return [float(action)]


def _action_rows(actions: list[Any] | None) -> list[list[float] | None] | None:
    if actions is None:
        return None
    return [None if action is None else _action_row(action) for action in actions]


def json_answer(answer: BaseModel, status_code: int = status.HTTP_200_OK) -> Response:
    """``answer`` as the JSON body of a route that declares its type as ``response_model``.

    The model was validated as it was built. Returned as is, FastAPI would validate it again
    against the response model, in a second hop to the threadpool for a plain ``def``
    route, before serialising it; returned as a Response it is serialised once, to the
    same bytes. The busiest routes answer this way.
    """
    return Response(answer.model_dump_json(), status_code, media_type="application/json")


def participant_state(
    session: Session, participant: Participant, design: StudyDesign
) -> ParticipantState:
    """Where ``participant`` is: phase, skill, guidance, the box and the saved sliders."""
    completed = participant.completed_at is not None
    visits = session_state(session, participant, design)
    saved = NO_SAVED_SLIDERS if completed else current_sliders(session, participant)
    draft, draft_actions = saved.points, saved.actions
    code = participant.completion_code if completed or visits.closed else None
    outcome: Outcome = "closed" if visits.closed else "completed"
    phase = current_phase_design(participant, design)
    skill = phase.skill
    guided = is_guided_now(participant, design)
    actions = phase.demonstration == "actions"
    # The replay of the trial just submitted comes before whatever follows it, the end too.
    replay = pending_replay(session, participant, design)
    step: TrialStep | QuestionnaireStep | WaitStep | ClosedStep | ReplayStep | None
    if replay is not None:
        step = ReplayStep(phase=replay.phase, trial=replay.trial, skill=replay.skill)
    else:
        step = None if completed else _step(session, participant, design, skill, guided, visits)
    return ParticipantState(
        phase=participant.current_phase,
        phases_total=design.phases_total,
        skill=skill,
        guided=guided,
        completed=completed,
        points_per_trial=design.points_per_trial,
        domain=design.via_domain.bounds(),
        draft=None if draft is None else [_named(point, design) for point in draft],
        completion_code=code,
        completion_url=None if code is None else design.outcome_link(outcome, code),
        step=step,
        robot=design.robot,
        session=visits.session,
        sessions_total=visits.sessions_total,
        trial=participant.current_trial,
        trials_total=phase.trials,
        demonstration=phase.demonstration,
        given_states=[dict(state) for state in phase.given_states or ()] if actions else None,
        action_bound=phase.action_bound if actions else None,
        feedback=list(feedback_now(participant, design)),
        draft_actions=None
        if draft_actions is None
        else [
            None if row is None else design.robot_model.named_action(row) for row in draft_actions
        ],
    )


def _named(point: tuple[float, ...], design: StudyDesign) -> dict[str, float]:
    return dict(zip(design.coordinate_names, point, strict=True))


def _step(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    skill: str,
    guided: bool,
    visits: SessionState,
) -> TrialStep | QuestionnaireStep | WaitStep | ClosedStep:
    questionnaire = pending_questionnaire(session, participant, design)
    if questionnaire is None:
        if visits.visit is not None and visits.closed:
            return ClosedStep(session=visits.session, closes_at=visits.visit.closes_at)
        if visits.visit is not None and visits.waiting:
            return WaitStep(
                session=visits.session,
                opens_at=visits.visit.opens_at,
                closes_at=visits.visit.closes_at,
                return_path=f"/return/{visits.visit.return_key}",
            )
        return TrialStep(phase=participant.current_phase, skill=skill, guided=guided)
    return QuestionnaireStep(
        name=questionnaire.name,
        title=questionnaire.title,
        intro=questionnaire.intro,
        items=list(questionnaire.items),
        draft=answers_draft(session, participant, questionnaire.name),
    )


def read_participant_state(
    session: Session, token: str | None, design: StudyDesign, now: datetime | None = None
) -> ParticipantState:
    """The state of the participant holding ``token``, read without the write lock.

    A participant waiting for a session that has opened starts it here (a short write):
    asking where they are is what a returning participant's page does first.
    """
    now = now or utcnow()
    begin_reading(session)
    participant = authenticate(session, token)
    state = participant_state(session, participant, design)
    session.commit()
    if isinstance(state.step, WaitStep) and now >= state.step.opens_at:
        participant = authenticate(session, token)
        start_due_session(session, participant, design, now)
        state = participant_state(session, participant, design)
        session.commit()
    mark_seen_after_reading(session, participant, design, now)
    return state


# Routers already built, by design (its JSON, checked against the design itself on a hit).
_BUILT_ROUTERS: OrderedDict[str, tuple[StudyDesign, APIRouter]] = OrderedDict()
_ROUTERS_KEPT = 16


def participant_router(design: StudyDesign) -> APIRouter:
    """The participant API, its bodies validated (and documented) exactly for ``design``.

    Built once per design: its body models and its routes cost tens of milliseconds to
    make, and a process that makes many apps of one study (a test suite, a pilot) would
    build the same router again for each. The router holds no state of its own (the rate
    limits and the rest live in each app's state), so apps may share it.
    """
    key = design.model_dump_json()
    built = _BUILT_ROUTERS.get(key)
    if built is None or built[0] != design:
        built = (design, _build_participant_router(design))
        _BUILT_ROUTERS[key] = built
        while len(_BUILT_ROUTERS) > _ROUTERS_KEPT:
            _BUILT_ROUTERS.popitem(last=False)
    _BUILT_ROUTERS.move_to_end(key)
    return built[1]


def _build_participant_router(design: StudyDesign) -> APIRouter:
    bodies = request_bodies(design)
    # mypy sees these as variables, not types; FastAPI reads them as the bodies' types, and
    # each route casts its body to the static base the model subclasses to read its fields.
    DraftBody = bodies.draft
    EventBody = bodies.client_event
    ScoreBody = bodies.score
    DemonstrationBody = bodies.demonstration
    skill_names = {"enum": list(design.skills)}
    SkillName = Annotated[
        str, UrlPath(description="a skill of the study", json_schema_extra=skill_names)
    ]
    EnrolmentBody = bodies.enrolment
    router = APIRouter(prefix="/api", tags=["participant"])
    own = APIRouter(responses=NEEDS_TOKEN, route_class=ParticipantRoute)
    # The routes act on ``design`` itself (the app's, which never changes while it runs),
    # not on a dependency that would fetch it again for every request.

    @router.post(
        "/participants",
        operation_id="enrol",
        status_code=status.HTTP_201_CREATED,
        response_model=ParticipantCreated,
        responses={
            201: {"links": _ENROLMENT_LINKS},
            200: {
                "model": ParticipantCreated,
                "description": "a repeat (same enrolment_key) of a consent request whose "
                "answer was lost: the same participant, with a new token",
                "links": _ENROLMENT_LINKS,
            },
            409: _refusal(
                "this recruiter id has already started, or this browser takes part already "
                "(its cookie), or did until a return link signed its participant in elsewhere"
            ),
            **RATE_LIMITED,
        },
    )
    def enrol(
        body: EnrolmentBody,  # type: ignore[valid-type]
        request: Request,
        session: SessionDep,
        now: NowDep,
    ) -> Response:
        """Start the study after consent; the token comes back in the body and as a cookie."""
        # Here and not as a dependency: one that took the body too would validate it again
        # and report each of its problems twice.
        consent = cast(ParticipantCreate, body)
        limit_enrolments.check(request, consent.enrolment_key)
        begin_durable(session)  # the participant is told they are enrolled
        enrolment = create_participant(
            session,
            design,
            assignment_seed=request.app.state.settings.assignment_seed,
            external_id=consent.external_id,
            enrolment_key=consent.enrolment_key,
            held_token=_token_from(request),
            recruiter_params=consent.recruiter_params,
            now=now,
        )
        limit_enrolments.stored(request, consent.enrolment_key)
        created = ParticipantCreated(
            token=enrolment.token,
            phase=enrolment.participant.current_phase,
            phases_total=design.phases_total,
        )
        response = json_answer(
            created, status.HTTP_201_CREATED if enrolment.created else status.HTTP_200_OK
        )
        set_participant_cookie(request, response, enrolment.token)
        return response

    @own.get("/participants/me", operation_id="my_state", response_model=ParticipantState)
    def my_state(token: TokenDep, session: SessionDep, now: NowDep) -> Response:
        """Where the participant is: phase, skill, guidance, the box and the saved sliders."""
        return json_answer(read_participant_state(session, token, design, now))

    @own.put(
        "/participants/me/draft",
        operation_id="save_draft",
        status_code=status.HTTP_204_NO_CONTENT,
        dependencies=[Depends(limit_events.dependency)],
        responses={409: _refusal("not the current phase or trial"), **RATE_LIMITED},
    )
    def put_draft(
        body: DraftBody,  # type: ignore[valid-type]
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> None:
        """Save the sliders' current values so that a reload or a second tab restores them."""
        draft = cast(PhasePointsBody, body)
        begin_reading(session)
        save_draft(
            session,
            authenticate(session, token),
            design,
            phase=draft.phase,
            trial=draft.trial,
            points=_points_or_none(draft.points, design),
            actions=_action_rows(draft.taught_actions()),
            now=now,
        )

    @own.post(
        "/participants/me/events",
        operation_id="log_event",
        status_code=status.HTTP_204_NO_CONTENT,
        dependencies=[Depends(limit_events.dependency)],
        responses=RATE_LIMITED,
    )
    def post_event(
        body: EventBody,  # type: ignore[valid-type]
        request: Request,
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> None:
        """Log a page view, focus change, trial display or slider move."""
        event = cast(ClientEventFields, body)
        begin_reading(session)
        record_client_event(
            session,
            authenticate(session, token),
            design,
            kind=event.kind,
            phase=event.phase,
            detail=event.detail,
            max_detail_bytes=request.app.state.settings.max_event_detail_bytes,
            now=now,
        )

    @own.post(
        "/participants/me/score",
        operation_id="check_score",
        response_model=ScoreResponse,
        dependencies=[Depends(limit_score_checks.dependency)],
        responses={409: _refusal("the current trial is not guided"), **RATE_LIMITED},
    )
    def check_score(
        body: ScoreBody,  # type: ignore[valid-type]
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> Response:
        """100 |det Phibar| of the points; only in a guided trial."""
        request = cast(PointsBody, body)
        points = _as_tuples(request.points, design)
        begin_reading(session)
        participant = authenticate(session, token)
        score = score_points(session, participant, design, points, now, request.trial)
        return json_answer(ScoreResponse(score=score))

    @own.post(
        "/participants/me/demonstrations",
        operation_id="submit_demonstration",
        status_code=status.HTTP_201_CREATED,
        response_model=DemonstrationOutcome,
        responses={
            201: {"links": _NEXT_PHASE_LINKS},
            200: {"model": DemonstrationOutcome, "description": "a repeat of a submitted trial"},
            409: _refusal("not the current phase or trial, or the study is completed"),
        },
    )
    def submit(
        body: DemonstrationBody,  # type: ignore[valid-type]
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> Response:
        """Submit the trial's via points, or its actions at the given states (once); the
        answer says what comes next."""
        demonstration = cast(PhasePointsBody, body)
        rows = _action_rows(demonstration.taught_actions())
        begin_reading(session)
        outcome = submit_demonstration(
            session,
            authenticate(session, token),
            design,
            phase=demonstration.phase,
            trial=demonstration.trial,
            points=_points_or_none(demonstration.points, design),
            # A submitted action is never null (the body's model refuses one).
            actions=None if rows is None else [row for row in rows if row is not None],
            now=now,
        )
        answer = DemonstrationOutcome(
            next_phase=outcome.next_phase,
            completed=outcome.completed,
            completion_code=outcome.completion_code,
        )
        return json_answer(
            answer, status.HTTP_201_CREATED if outcome.created else status.HTTP_200_OK
        )

    @router.get(
        "/robot",
        operation_id="robot",
        response_model=RobotDescription,
    )
    def robot() -> Response:
        """What a page needs to draw the study's robot and set its via points: its kind and
        body, every coordinate's name, unit, range and display scale, the reach."""
        return robot_response(design)

    @router.get(
        "/skills/{name}/trajectory",
        operation_id="trajectory",
        response_model=trajectory_model(design),
        responses={404: _refusal("not a skill of the study")},
    )
    def trajectory(name: SkillName, fps: Annotated[int, Query(ge=1, le=MAX_FPS)] = 60) -> Response:
        """The skill's target behaviour (the 10 kHz rollout) at ``fps`` frames per second."""
        return trajectory_response(name, design, fps)

    _replay_routes(own, design)
    if bodies.optimal_action is not None and bodies.optimal_action_answer is not None:
        _optimal_action_route(own, design, bodies.optimal_action, bodies.optimal_action_answer)
    if design.questionnaires:
        _questionnaire_routes(own, design, bodies.questionnaires)
    if design.sessions:
        _return_visit_routes(router, own, design)
    router.include_router(own)
    return router


PhaseNumber = Annotated[int, UrlPath(ge=1, description="a phase of the study, 1-based")]
TrialNumber = Annotated[int, UrlPath(ge=1, description="a trial of that phase, 1-based")]


def _replay_routes(own: APIRouter, design: StudyDesign) -> None:
    """The replay feedback: the learnt movement of a submitted trial, and going on from it.

    Every study has the routes (a study without the replay answers 409), so that a client
    learns from the schema what a refusal says.
    """
    refusals: dict[int | str, dict[str, Any]] = {
        404: _refusal("the study has no such phase or trial"),
        409: _refusal(
            "the study gives no replay in this trial to this participant, or the trial is "
            "not submitted yet"
        ),
    }

    @own.get(
        "/participants/me/trials/{phase}/{trial}/learnt",
        operation_id="learnt_movement",
        response_model=learnt_movement_model(design),
        responses=refusals,
    )
    def learnt(
        phase: PhaseNumber,
        trial: TrialNumber,
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
        fps: Annotated[int, Query(ge=1, le=MAX_FPS)] = 60,
    ) -> Response:
        """What the robot learnt from the participant's submission of this trial, and the
        target, at ``fps`` frames per second; only after the submission, where the study
        gives this participant the replay in this trial."""
        begin_reading(session)
        participant = authenticate(session, token)
        movement = learnt_movement(session, participant, design, phase, trial)
        session.commit()
        mark_seen_after_reading(session, participant, design, now)
        return Response(learnt_json(movement, fps), media_type="application/json", headers=NO_STORE)

    @own.post(
        "/participants/me/trials/{phase}/{trial}/continue",
        operation_id="continue_after_replay",
        status_code=status.HTTP_201_CREATED,
        responses={
            200: {"model": ReplayContinuedResponse, "description": "a repeat: the first record"},
            **refusals,
            409: _refusal(
                "no replay in this trial for this participant, the trial is not submitted "
                "yet, or a later trial was submitted before going on"
            ),
        },
    )
    def continue_replay(
        phase: PhaseNumber,
        trial: TrialNumber,
        response: Response,
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> ReplayContinuedResponse:
        """Go on from the replay of this trial: records when, and the seconds spent on it."""
        begin_durable(session)
        outcome = continue_after_replay(
            session, authenticate(session, token), design, phase, trial, now
        )
        if not outcome.created:
            response.status_code = status.HTTP_200_OK
        return ReplayContinuedResponse(
            phase=outcome.phase,
            trial=outcome.trial,
            continued_at=outcome.continued_at,
            feedback_seconds=outcome.feedback_seconds,
        )


def _optimal_action_route(
    own: APIRouter,
    design: StudyDesign,
    request_type: type[OptimalActionFields],
    answer_type: type[BaseModel],
) -> None:
    """``POST /participants/me/optimal-action``, in a study with actions phases."""
    OptimalActionBody = request_type

    @own.post(
        "/participants/me/optimal-action",
        operation_id="reveal_optimal_action",
        response_model=answer_type,
        responses={
            409: _refusal(
                "the trial does not show the optimal action, is not the current one, or "
                "another action was confirmed at this state"
            )
        },
    )
    def reveal(
        body: OptimalActionBody,  # type: ignore[valid-type]
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> Any:
        """Confirm the action at one given state and see the optimal action there (only
        where the trial gives that feedback); a repeat answers the same."""
        request = cast(OptimalActionFields, body)
        begin_durable(session)  # the confirmed action cannot change once shown
        reveal = reveal_optimal_action(
            session,
            authenticate(session, token),
            design,
            phase=request.phase,
            trial=request.trial,
            index=request.index,
            action=_action_row(request.action),
            now=now,
        )
        return answer_type.model_validate(
            {
                "index": reveal.index,
                "action": design.robot_model.named_action(reveal.action),
                "optimal": design.robot_model.named_action(reveal.optimal),
            }
        )


def _questionnaire_routes(
    own: APIRouter, design: StudyDesign, submissions: dict[str, type[Any]]
) -> None:
    """Drafts and submissions of the study's questionnaires (a study without has neither).

    A draft may hold unfinished answers, so its body is any answers; each questionnaire's
    submission has a route of its own whose body the schema states exactly (each item's
    type, the required ones). Either is checked item by item by the service, so that the
    422 names the item (``answers.<item>``).
    """
    names = {"enum": [questionnaire.name for questionnaire in design.questionnaires]}
    QuestionnaireName = Annotated[
        str, UrlPath(description="a questionnaire of the study", json_schema_extra=names)
    ]

    @own.put(
        "/participants/me/answers/{name}",
        operation_id="save_answers_draft",
        status_code=status.HTTP_204_NO_CONTENT,
        dependencies=[Depends(limit_events.dependency)],
        responses={
            404: _refusal("not a questionnaire of the study"),
            409: _refusal("not this questionnaire's turn"),
            **RATE_LIMITED,
        },
    )
    def put_answers_draft(
        name: QuestionnaireName,
        body: QuestionnaireAnswersRequest,
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> None:
        """Save the answers given so far (finished or not) so that a reload restores them."""
        save_answers_draft(
            session,
            authenticate(session, token),
            design,
            name=name,
            answers=body.answers,
            now=now,
        )

    for questionnaire, body_type in submissions.items():
        _submission_route(own, design, questionnaire, body_type)


def _submission_route(own: APIRouter, design: StudyDesign, name: str, body_type: type[Any]) -> None:
    """``POST /participants/me/questionnaires/<name>``, its body exact for the questionnaire."""
    AnswersBody = body_type

    @own.post(
        f"/participants/me/questionnaires/{name}",
        operation_id=f"submit_questionnaire_{name}",
        status_code=status.HTTP_201_CREATED,
        responses={
            200: {
                "model": QuestionnaireSubmitted,
                "description": "a repeat of a submitted questionnaire with the same answers",
            },
            409: _refusal("not this questionnaire's turn, or other answers to one submitted"),
        },
    )
    def post_questionnaire(
        body: AnswersBody,  # type: ignore[valid-type]
        response: Response,
        token: TokenDep,
        session: SessionDep,
        now: NowDep,
    ) -> QuestionnaireSubmitted:
        """Submit the questionnaire's answers (once); a 422 names the item at fault."""
        begin_durable(session)
        outcome = submit_questionnaire(
            session,
            authenticate(session, token),
            design,
            name=name,
            answers=cast(QuestionnaireAnswersRequest, body).answers,
            now=now,
        )
        if not outcome.created:
            response.status_code = status.HTTP_200_OK
        return QuestionnaireSubmitted(
            name=outcome.name, answers=outcome.answers, submitted_at=outcome.submitted_at
        )


def _return_visit_routes(router: APIRouter, own: APIRouter, design: StudyDesign) -> None:
    """Signing in again from a return link, and the return window as a calendar file."""

    @router.post(
        "/participants/return",
        operation_id="return_visit",
        responses={404: _refusal("no participant between sessions has this key")},
    )
    def return_visit(
        body: ReturnRequest,
        request: Request,
        response: Response,
        session: SessionDep,
        now: NowDep,
    ) -> ParticipantCreated:
        """Sign in with the return link's key (or the recruiter id): a new token."""
        enrolment = return_with_key(session, design, body.key, now)
        set_participant_cookie(request, response, enrolment.token)
        return ParticipantCreated(
            token=enrolment.token,
            phase=enrolment.participant.current_phase,
            phases_total=design.phases_total,
        )

    @own.get(
        "/participants/me/calendar.ics",
        operation_id="return_calendar",
        name="return_calendar",
        response_class=Response,
        responses={
            200: {
                "content": {CALENDAR_MEDIA_TYPE: {"schema": {"type": "string"}}},
                "description": "an iCalendar file (RFC 5545) of the next session's window",
            },
            409: _refusal("not between two sessions"),
        },
    )
    def calendar(request: Request, token: TokenDep, session: SessionDep, now: NowDep) -> Response:
        """The next session's window as an event to add to a calendar (.ics)."""
        state = read_participant_state(session, token, design, now)
        if not isinstance(state.step, WaitStep):
            raise Conflict("there is no session to come back for now")
        link = str(request.base_url).rstrip("/") + state.step.return_path
        return Response(
            return_calendar(
                state.step.session, state.step.opens_at, state.step.closes_at, link, now
            ),
            media_type=CALENDAR_MEDIA_TYPE,
            headers={"Content-Disposition": 'attachment; filename="return-visit.ics"'},
        )


# The target behaviour never changes while the server runs: browsers may keep it for an
# hour, and the server builds each (skill, fps) answer once.
TRAJECTORY_CACHE_CONTROL = "public, max-age=3600"


@lru_cache(maxsize=64)
def _trajectory_json(skill: Skill, fps: int) -> bytes:
    rollout = target_rollout(skill)
    if skill.robot == "pendulum":
        times, q, qd = downsample_rollout(rollout, fps)
        trajectory = Trajectory(
            skill=skill.name, fps=fps, times=times.tolist(), q=q.tolist(), qd=qd.tolist()
        )
        return trajectory.model_dump_json().encode()
    robot = skill.robot_model
    frames = frame_indices(rollout, fps)
    times = rollout.times[frames].tolist()
    body: dict[str, Any] = {"skill": skill.name, "fps": fps, "times": times}
    for column, name in enumerate(robot.coordinate_names):
        body[name] = rollout.states[frames, column].tolist()
    if rollout.robot_states is not None:
        for column, name in enumerate(robot.joint_angles):
            body[name] = rollout.robot_states[frames, column].tolist()
    return json.dumps(body, separators=(",", ":")).encode()


NO_STORE = {"Cache-Control": "no-store"}


def _movement_body(skill: Skill, rollout: Rollout, fps: int) -> dict[str, Any]:
    """A rollout of ``skill`` at ``fps`` with the trajectory endpoint's fields for its robot."""
    frames = frame_indices(rollout, fps)
    body: dict[str, Any] = {
        "skill": skill.name,
        "fps": fps,
        "times": rollout.times[frames].tolist(),
    }
    for column, name in enumerate(skill.robot_model.coordinate_names):
        body[name] = rollout.states[frames, column].tolist()
    if rollout.robot_states is not None:
        for column, name in enumerate(skill.robot_model.joint_angles):
            body[name] = rollout.robot_states[frames, column].tolist()
    return body


def _replay_measure(movement: LearntMovement) -> dict[str, Any] | None:
    """What the replay says of the learnt movement, as the phase's replay_measure chose."""
    if movement.measure == "e_rmse":
        return {"kind": "e_rmse", "e_rmse": movement.e_rmse}
    if movement.measure == "summary":
        return {"kind": "summary", "verdict": movement.verdict}
    return None


def learnt_json(movement: LearntMovement, fps: int) -> bytes:
    """The replay's JSON: the learnt and the target movement on the same frames."""
    skill = movement.skill
    body = {
        "phase": movement.phase,
        "trial": movement.trial,
        "skill": skill.name,
        "fps": fps,
        "diverged": movement.diverged,
        "measure": _replay_measure(movement),
        "learnt": _movement_body(skill, movement.learnt, fps),
        "target": _movement_body(skill, target_rollout(skill), fps),
    }
    # pydantic's serializer: ten times faster than json.dumps on these many floats.
    return to_json(body)


def trajectory_response(name: str, design: StudyDesign, fps: int) -> Response:
    """The JSON of the study's skill ``name`` at ``fps``; NotFound for another name."""
    if name not in design.skills:
        known = ", ".join(design.skills)
        raise NotFound(f"unknown skill {name!r}; the study's skills: {known}")
    return Response(
        _trajectory_json(design.skill(name), fps),
        media_type="application/json",
        headers={"Cache-Control": TRAJECTORY_CACHE_CONTROL},
    )


def robot_description(design: StudyDesign) -> dict[str, Any]:
    """The study's robot as :meth:`~app.teaching.Robot.describe` gives it for its domain."""
    return design.robot_model.describe(design.via_domain)


def robot_response(design: StudyDesign) -> Response:
    """:func:`robot_description` as JSON; it never changes while the server runs."""
    return Response(
        RobotDescription.model_validate(robot_description(design)).model_dump_json(),
        media_type="application/json",
        headers={"Cache-Control": TRAJECTORY_CACHE_CONTROL},
    )
