"""The participant's HTML pages: consent, instructions, the current trial, the replay of a
submitted trial and completion.

The pages hold no protocol of their own: who the participant is, their phase and whether
the trial is guided come from the same services as the JSON API, and the browser scripts
do the rest through that API. Whether a trial is guided is decided here, on the server: a
trial that is not guided is rendered without the score panel and without its script, so
neither its page nor its data mention the score.

Every page needs the participant's cookie except the consent page and the page for declining
consent (no participant is made without consent); without one a page sends the visitor to
the consent page, and with one the consent page sends them on to
where they are in the study (the instructions until they first move a slider of phase 1).

The pages draw the study's robot: the consent page, the walk-through and the trial take their
robot-specific text and via point inputs from ``templates/robots/<robot>.html`` (the
pendulum's exactly as before); a robot other than the pendulum also gets its description
(``Robot.describe``) in the page, for its drawing.

Every page is in the study's language, or in the one the participant's browser asks for
(Accept-Language) among those the study offers; its text comes from that language's
catalog (``app.i18n``), its scripts' words from the page (``app.script_messages``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Annotated

import jinja2
from fastapi import APIRouter, Depends, Form, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from sqlalchemy.orm import Session

from app.db import SessionDep, begin_reading
from app.design import Outcome, StudyDesign
from app.i18n import (
    decimal_formatter,
    html_language,
    negotiate_language,
    numbers_formatter,
    translations,
)
from app.routes.action_inputs import (
    ActionInputs,
    ConfirmedAction,
    actions_trial_data,
    api_action,
)
from app.routes.api import (
    DesignDep,
    MaybeTokenDep,
    NowDep,
    read_participant_state,
    robot_description,
    set_participant_cookie,
)
from app.routes.arm_inputs import ArmInputPosition, ArmInputs, spread_starts
from app.routes.study_outline import StudyOutline
from app.schemas import (
    ClosedStep,
    ParticipantState,
    QuestionnaireStep,
    ReplayStep,
    TrialStep,
    WaitStep,
)
from app.script_messages import script_messages
from app.services.actions import reveals_of_trial
from app.services.errors import NotAuthenticated, NotFound
from app.services.participants import (
    AlreadyInStudy,
    already_in_study,
    authenticate,
    return_with_key,
)
from app.services.previews import PreviewView, jump_preview, preview_view
from app.services.sessions import FinishedPart, finished_by_return_key, participant_by_return_key
from app.session_design import SessionPlan

REPO_ROOT = Path(__file__).resolve().parents[2]
TEMPLATES_DIR = REPO_ROOT / "templates"
# The pages link static/favicon.svg; browsers and tools that ask for the classic address
# anyway get the same icon there rather than a 404 in every console.
FAVICON = REPO_ROOT / "static" / "favicon.ico"
FAVICON_CACHE = {"Cache-Control": "public, max-age=86400"}

# Query parameters that carry the recruiter's participant id, in order of preference
# (Prolific's, then a generic one); every other parameter is kept as recruiter context.
RECRUITER_ID_PARAMS = ("PROLIFIC_PID", "participant")
# The velocity slider's resolution [rad/s] (one decimal); angles move in whole degrees.
VELOCITY_DECIMALS = 1
VELOCITY_STEP = 10**-VELOCITY_DECIMALS
# A page shows one participant's state at one moment: never serve it from a cache.
NO_STORE = {"Cache-Control": "no-store"}

router = APIRouter(include_in_schema=False)


def _state_or_none(
    token: MaybeTokenDep, session: SessionDep, design: DesignDep, now: NowDep
) -> ParticipantState | None:
    try:
        return read_participant_state(session, token, design, now)
    except NotAuthenticated:
        session.rollback()  # the reading transaction the look-up began
        return None


MaybeStateDep = Annotated[ParticipantState | None, Depends(_state_or_none)]


def _preview_or_none(
    state: MaybeStateDep, token: MaybeTokenDep, session: SessionDep, design: DesignDep
) -> PreviewView | None:
    # A visitor who is no participant is sent elsewhere before any bar is drawn.
    return None if state is None else preview_view(session, token, design)


# The preview bar of an experimenter's preview; None (no bar) for every participant.
PreviewDep = Annotated[PreviewView | None, Depends(_preview_or_none)]


@dataclass(frozen=True)
class SliderRange:
    """The sliders' bounds: whole degrees for the angle, VELOCITY_STEP for the velocity.

    The bounds are rounded inwards so that no slider position lies outside the study's box.
    """

    q_min: int
    q_max: int
    qd_min: float
    qd_max: float
    qd_step: float = VELOCITY_STEP

    @classmethod
    def of(cls, design: StudyDesign) -> SliderRange:
        q_low, q_high = design.q_range
        qd_low, qd_high = design.qd_range
        return cls(
            q_min=math.ceil(math.degrees(q_low)),
            q_max=math.floor(math.degrees(q_high)),
            qd_min=round(math.ceil(qd_low / VELOCITY_STEP) * VELOCITY_STEP, VELOCITY_DECIMALS),
            qd_max=round(math.floor(qd_high / VELOCITY_STEP) * VELOCITY_STEP, VELOCITY_DECIMALS),
        )


@dataclass(frozen=True)
class SliderPosition:
    """Where one via point's sliders start: the saved draft, or at rest hanging down."""

    index: int
    q_degrees: int
    qd: float

    @classmethod
    def of(cls, index: int, q: float, qd: float, sliders: SliderRange) -> SliderPosition:
        # The draft was set on these sliders, so rounding to their steps gives it back.
        q_degrees = round(math.degrees(q))
        velocity = round(qd, VELOCITY_DECIMALS)
        return cls(
            index=index,
            q_degrees=min(max(q_degrees, sliders.q_min), sliders.q_max),
            qd=min(max(velocity, sliders.qd_min), sliders.qd_max),
        )


PENDULUM = "pendulum"


def _robot_context(
    design: StudyDesign, draft: Sequence[Mapping[str, float]] | None, points_per_trial: int
) -> dict[str, object]:
    """What the templates need of the study's robot: its name, the via point inputs' bounds
    (``sliders``) and where each of ``points_per_trial`` points starts (``points``: the
    draft, or the robot at rest: the pendulum's at its start, the arm's spread apart, but
    the walk-through's one point at its start), and for a robot other than the pendulum its
    description for the drawing (``robot_description``)."""
    starts: list[Mapping[str, float]] = list(draft or [])
    if design.robot == PENDULUM:
        sliders = SliderRange.of(design)
        if len(starts) != points_per_trial:
            starts = [{"q": 0.0, "qd": 0.0}] * points_per_trial
        return {
            "robot": PENDULUM,
            "sliders": sliders,
            "points": [
                SliderPosition.of(i, point["q"], point["qd"], sliders)
                for i, point in enumerate(starts, 1)
            ],
            "robot_description": None,
        }
    robot, domain = design.robot_model, design.via_domain
    description = robot.describe(domain)
    inputs = ArmInputs.of(domain, float(description["max_reach"] or description["reach"]))
    if len(starts) != points_per_trial and points_per_trial == 1:
        # The walk-through's one point starts where the arm does.
        starts = [dict(zip(robot.coordinate_names, robot.default_x0, strict=True))]
    elif len(starts) != points_per_trial:
        starts = spread_starts(inputs, points_per_trial)
    return {
        "robot": design.robot,
        "sliders": inputs,
        "points": [ArmInputPosition.of(i, point, inputs) for i, point in enumerate(starts, 1)],
        "robot_description": description,
    }


def _robot_scripts(design: StudyDesign) -> list[str]:
    """The groups of script messages the robot's drawing and inputs need beyond the common
    ones (the pendulum's are common: every study so far had it)."""
    return [] if design.robot == PENDULUM else [design.robot]


def _redirect(request: Request, page: str) -> RedirectResponse:
    return RedirectResponse(request.url_for(page), status_code=303, headers=NO_STORE)


def _where_is(state: ParticipantState, design: StudyDesign) -> str:
    """The page of where the participant is: a newcomer has not started phase 1 yet, and
    one who has come back for a session has not started its first trial."""
    if isinstance(state.step, ReplayStep):  # before the next trial, and before the end
        return "replay_page"
    if state.completed or isinstance(state.step, ClosedStep):
        return "done_page"
    if isinstance(state.step, QuestionnaireStep):
        return "questionnaire_page"
    if isinstance(state.step, WaitStep):
        return "wait_page"
    untouched = state.trial == 1 and state.draft is None and state.draft_actions is None
    if state.phase == 1 and untouched:
        return "instructions_page"
    first_of_session = state.session > 1 and (
        state.phase == SessionPlan.of(design).first_phase_of(state.session)
    )
    if first_of_session and untouched:
        return "welcome_page"
    return "study_page"


@cache
def templates_in(language: str) -> Jinja2Templates:
    """The participant pages' templates with ``language``'s catalog installed (one
    environment per language: each renders with its own gettext and number format)."""
    environment = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES_DIR),
        autoescape=jinja2.select_autoescape(),
        extensions=["jinja2.ext.i18n"],
    )
    # Added to the environment by jinja2.ext.i18n, so type checkers cannot see it.
    environment.install_gettext_translations(  # type: ignore[attr-defined]
        translations(language), newstyle=True
    )
    environment.filters["decimal"] = decimal_formatter(language)
    environment.filters["numbers"] = numbers_formatter(language)
    return Jinja2Templates(env=environment)


def page_language(request: Request, design: StudyDesign) -> str:
    """The study's language, or the browser's choice among the study's languages."""
    return negotiate_language(
        request.headers.get("accept-language"), design.languages, design.language
    )


def _render(
    request: Request,
    design: StudyDesign,
    template: str,
    scripts: Sequence[str],
    preview: PreviewView | None = None,
    **context: object,
) -> HTMLResponse:
    """Render ``template`` in the page's language, with the messages of its ``scripts``
    (groups of app.script_messages) and, for a preview, the preview bar."""
    language = page_language(request, design)
    headers = {**NO_STORE, "Content-Language": html_language(language)}
    if design.languages:
        # The same address answers in another language to another browser.
        headers["Vary"] = "Accept-Language"
    context = {
        **context,
        "html_lang": html_language(language),
        "preview": preview,
        # Who to ask, for the pages that name it (templates/contact.html).
        "contact": design.contact,
        "contact_email": design.consent.contact_email,
        "script_messages": script_messages(scripts, translations(language)),
    }
    return templates_in(language).TemplateResponse(request, template, context, headers=headers)


@router.get("/", name="consent_page")
def consent_page(
    request: Request,
    state: MaybeStateDep,
    design: DesignDep,
    token: MaybeTokenDep,
    session: SessionDep,
) -> Response:
    """The study link: what the study is and records, and the consent checkbox; for
    someone in the study already, where they go on instead."""
    if state is not None:
        return _redirect(request, _where_is(state, design))
    params = dict(request.query_params)
    id_param = next((name for name in RECRUITER_ID_PARAMS if params.get(name)), None)
    external_id = params.pop(id_param) if id_param else None
    begin_reading(session)
    already = already_in_study(session, token, external_id)
    if already is not None:
        return _already_in_study_page(request, session, design, already)
    session.commit()
    language = page_language(request, design)
    return _render(
        request,
        design,
        "consent.html",
        ["consent"],
        robot=design.robot,
        external_id=external_id,
        recruiter=params,
        outline=StudyOutline.of(design),
        consent=design.consent,
        lab_text=design.consent.text_in(language),
        language=language,
        can_decline=design.outcome_link("declined") is not None,
    )


def _already_in_study_page(
    request: Request, session: Session, design: StudyDesign, already: AlreadyInStudy
) -> Response:
    """409: no consent for someone in the study; what they do instead. A recruiter's
    participant whose id opens their next session (their return link's key too) is offered
    it; reads in the transaction the caller began and ends it."""
    external_id = already.participant.external_id
    return_url = None
    if not already.elsewhere and not already.finished and external_id is not None:
        try:
            participant_by_return_key(session, design, external_id)
            return_url = request.url_for("return_page", key=external_id)
        except NotFound:
            pass  # not between sessions: they go on in the browser they started in
    session.commit()
    page = _render(
        request,
        design,
        "already_in_study.html",
        [],
        elsewhere=already.elsewhere,
        finished=already.finished,
        external_id=external_id,
        return_url=return_url,
    )
    page.status_code = 409
    return page


@router.get("/declined", name="declined_page")
def declined_page(request: Request, design: DesignDep) -> Response:
    """Not taking part: back to the recruiter with the declined outcome's code, if any."""
    declined_link = design.outcome_link("declined")
    if declined_link is not None:
        return RedirectResponse(declined_link, status_code=303, headers=NO_STORE)
    return _render(request, design, "declined.html", [])


@router.get("/instructions", name="instructions_page")
def instructions_page(
    request: Request,
    state: MaybeStateDep,
    design: DesignDep,
    preview: PreviewDep,
    token: MaybeTokenDep,
    session: SessionDep,
) -> Response:
    """The interactive walk-through: the robot, a via point (or an action) to set, the task
    as the study file has it, with the participant's own group's feedback."""
    if state is None:
        return _redirect(request, "consent_page")
    if not isinstance(state.step, TrialStep):
        return _redirect(request, _where_is(state, design))
    begin_reading(session)
    group = authenticate(session, token).group
    session.commit()
    outline = StudyOutline.of(design, group)
    robot = _robot_context(design, None, 1)
    practice = _action_practice(design) if outline.actions_phases else {}
    return _render(
        request,
        design,
        "instructions.html",
        ["instructions", *(["actions"] if practice else []), *_robot_scripts(design)],
        preview,
        skill=design.phase(1).skill,
        v_max=design.v_max,
        **robot,
        **practice,
        outline=outline,
        phase=state.phase,
        phases_total=design.phases_total,
        points_per_trial=design.points_per_trial,
        video=design.instruction_video,
    )


# The practice action's task: a quarter of the bound, which the bound leaves room to pass.
PRACTICE_ACTION_SHARE = 0.25


def _action_practice(design: StudyDesign) -> dict[str, object]:
    """The walk-through's action to practise: the inputs of the study's first actions phase,
    at the robot at rest (the via point practice's start, not a given state of the study,
    so that the practice suggests no answer), and the task's least action."""
    bound = next(p.action_bound for p in design.phases if p.action_bound is not None)
    if design.robot == PENDULUM:
        state: dict[str, float] = {"q": 0.0, "qd": 0.0}
    else:
        state = dict(zip(design.coordinate_names, design.robot_model.default_x0, strict=True))
    return {
        "action_inputs": ActionInputs(bound=bound),
        "practice_state": state,
        "action_target": round(bound * PRACTICE_ACTION_SHARE, 1),
    }


@router.get("/study", name="study_page")
def study_page(
    request: Request,
    state: MaybeStateDep,
    design: DesignDep,
    preview: PreviewDep,
    token: MaybeTokenDep,
    session: SessionDep,
) -> Response:
    """The participant's current trial, with their saved sliders (or actions)."""
    if state is None:
        return _redirect(request, "consent_page")
    if not isinstance(state.step, TrialStep):
        return _redirect(request, _where_is(state, design))
    if state.demonstration == "actions":
        return _actions_page(request, state, design, preview, token, session)
    scripts = ["study", *(["guidance"] if state.guided else []), *_robot_scripts(design)]
    return _render(
        request,
        design,
        "study.html",
        scripts,
        preview,
        trial=state,
        v_max=design.v_max,
        **_robot_context(design, state.draft, state.points_per_trial),
    )


def _confirmed_actions(
    session: Session, token: str | None, design: StudyDesign, state: ParticipantState
) -> list[ConfirmedAction]:
    """The actions the participant confirmed so far in the current trial, each with the
    optimal action they were shown: a reload shows them again, fixed."""
    begin_reading(session)
    participant = authenticate(session, token)
    reveals = reveals_of_trial(session, participant, state.phase, state.trial)
    session.commit()
    names = design.robot_model.action_names
    return [
        ConfirmedAction(
            index=index,
            action=api_action(reveal.action, names),
            optimal=api_action(reveal.optimal, names),
        )
        for index, reveal in sorted(reveals.items())
    ]


def _actions_page(
    request: Request,
    state: ParticipantState,
    design: DesignDep,
    preview: PreviewView | None,
    token: str | None,
    session: Session,
) -> Response:
    """An actions trial: the given states one at a time and the action set at each. The
    optimal action (its button, script, words and the values confirmed so far) is in the
    page only where the trial gives that feedback."""
    optimal_action = "optimal_action" in state.feedback
    confirmed = _confirmed_actions(session, token, design, state) if optimal_action else None
    scripts = [
        "actions",
        *(["optimal_action"] if optimal_action else []),
        *_robot_scripts(design),
    ]
    return _render(
        request,
        design,
        "actions.html",
        scripts,
        preview,
        trial=state,
        v_max=design.v_max,
        robot=design.robot,
        robot_description=None if design.robot == PENDULUM else robot_description(design),
        given_states=state.given_states or [],
        action_inputs=ActionInputs.of(state),
        optimal_action=optimal_action,
        actions_trial=actions_trial_data(state, confirmed),
    )


@router.get("/replay", name="replay_page")
def replay_page(
    request: Request, state: MaybeStateDep, design: DesignDep, preview: PreviewDep
) -> Response:
    """After a trial with the replay feedback: what the robot learnt, over the target."""
    if state is None:
        return _redirect(request, "consent_page")
    if not isinstance(state.step, ReplayStep):
        return _redirect(request, _where_is(state, design))
    phase = design.phase(state.step.phase)
    return _render(
        request,
        design,
        "replay.html",
        ["replay", *_robot_scripts(design)],
        preview,
        step=state.step,
        phases_total=design.phases_total,
        trials_total=phase.trials,
        # What was submitted, in the page's words: via points, or actions at given states.
        by_actions=phase.demonstration == "actions",
        replay_measure=phase.replay_measure,
        v_max=design.v_max,
        robot=design.robot,
        robot_description=None if design.robot == PENDULUM else robot_description(design),
    )


@router.get("/welcome", name="welcome_page")
def welcome_page(
    request: Request, state: MaybeStateDep, design: DesignDep, preview: PreviewDep
) -> Response:
    """Back for a session: which session this is, what it holds, a reminder of the task."""
    if state is None:
        return _redirect(request, "consent_page")
    where = _where_is(state, design)
    if where != "welcome_page":
        return _redirect(request, where)
    plan = SessionPlan.of(design)
    first, last = plan.first_phase_of(state.session), plan.last_phase_of(state.session)
    questionnaires = [
        questionnaire
        for phase in range(first, last + 1)
        for questionnaire in design.questionnaires_after(phase)
    ]
    return _render(
        request,
        design,
        "welcome.html",
        [],
        preview,
        session=state.session,
        sessions_total=state.sessions_total,
        first_phase=first,
        last_phase=last,
        phases_total=design.phases_total,
        questionnaires=len(questionnaires),
        refresher=plan.visit(state.session).refresher_paragraphs,
    )


@router.get("/questionnaire", name="questionnaire_page")
def questionnaire_page(
    request: Request, state: MaybeStateDep, design: DesignDep, preview: PreviewDep
) -> Response:
    """The questionnaire due now, one question per line, with the answers saved so far."""
    if state is None:
        return _redirect(request, "consent_page")
    if not isinstance(state.step, QuestionnaireStep):
        return _redirect(request, _where_is(state, design))
    return _render(
        request, design, "questionnaire.html", ["questionnaire"], preview, step=state.step
    )


@router.get("/done", name="done_page")
def done_page(
    request: Request, state: MaybeStateDep, design: DesignDep, preview: PreviewDep
) -> Response:
    """The completion code, or the recruiter's completion link with the code in it."""
    if state is None:
        return _redirect(request, "consent_page")
    if _where_is(state, design) != "done_page":
        # Back to the trial (not to the instructions) while a trial comes now.
        trial = isinstance(state.step, TrialStep)
        return _redirect(request, "study_page" if trial else _where_is(state, design))
    if state.completion_url is not None:
        return RedirectResponse(state.completion_url, status_code=303, headers=NO_STORE)
    return _render(
        request,
        design,
        "done.html",
        ["done"],
        preview,
        completion_code=state.completion_code,
        phases_total=state.phases_total,
        closed=state.step if isinstance(state.step, ClosedStep) else None,
    )


@router.post("/preview/jump", name="preview_jump")
def preview_jump(
    request: Request,
    token: MaybeTokenDep,
    session: SessionDep,
    design: DesignDep,
    phase: Annotated[int, Form(ge=1)],
    now: NowDep,
) -> Response:
    """A preview's jump: a new preview of its group at ``phase``, in this browser."""
    jumped = jump_preview(session, authenticate(session, token), design, phase=phase, now=now)
    response = _redirect(request, "consent_page")
    set_participant_cookie(request, response, jumped.token)
    return response


@router.get("/wait", name="wait_page")
def wait_page(request: Request, state: MaybeStateDep, design: DesignDep, now: NowDep) -> Response:
    """Between sessions: when to come back, the return link and a calendar file."""
    if state is None:
        return _redirect(request, "consent_page")
    if not isinstance(state.step, WaitStep):
        return _redirect(request, _where_is(state, design))
    return _render(
        request,
        design,
        "wait.html",
        ["done"],  # the Copy button's words, for the code of the session just finished
        step=state.step,
        sessions_total=state.sessions_total,
        session_end=design.session_end(state.step.session - 1),
        early=now < state.step.opens_at and _came_back(request),
        return_link=str(request.base_url).rstrip("/") + state.step.return_path,
    )


def _finished_page(request: Request, design: StudyDesign, finished: FinishedPart) -> Response:
    """The return link of someone whose part is over: that it is, their code, and the
    recruiter's link of their outcome (followed, not forced: they may have been there)."""
    visit = finished.closed
    closed = None if visit is None else ClosedStep(session=visit.session, closes_at=visit.closes_at)
    outcome: Outcome = "completed" if closed is None else "closed"
    return _render(
        request,
        design,
        "done.html",
        ["done"],
        completion_code=finished.completion_code,
        phases_total=design.phases_total,
        closed=closed,
        finished_before=True,
        recruiter_link=design.outcome_link(outcome, finished.completion_code),
    )


def _came_back(request: Request) -> bool:
    """Whether the page was reached from a return link rather than the session's end."""
    return request.query_params.get("from") == "return"


@router.get("/return/{key}", name="return_page")
def return_page(
    key: str, request: Request, session: SessionDep, design: DesignDep, now: NowDep
) -> Response:
    """A return link: signs the participant in again (a new cookie) and shows where they are."""
    try:
        enrolment = return_with_key(session, design, key, now)
    except NotFound:
        session.rollback()
        finished = finished_by_return_key(session, design, key)
        session.commit()
        if finished is not None:
            return _finished_page(request, design, finished)
        page = _render(request, design, "return_refused.html", [])
        page.status_code = 404
        return page
    response = RedirectResponse(
        str(request.url_for("wait_page")) + "?from=return", status_code=303, headers=NO_STORE
    )
    set_participant_cookie(request, response, enrolment.token)
    return response


def not_found_page(request: Request) -> HTMLResponse:
    """What a browser is shown at an address that leads nowhere: a page that says so and
    names who to ask, rather than the API's JSON (app.main sends page requests here)."""
    page = _render(request, request.app.state.design, "not_found.html", [])
    page.status_code = 404
    return page


@router.get("/favicon.ico", name="favicon")
def favicon() -> FileResponse:
    """The site's icon, for clients that ask for /favicon.ico whatever the page links."""
    return FileResponse(FAVICON, media_type="image/x-icon", headers=FAVICON_CACHE)
