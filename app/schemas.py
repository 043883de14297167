"""Request and response bodies of the participant API.

Numbers are strict: a string such as ``"1.5"`` is refused rather than converted, and NaN or
infinity never gets in. The bodies that carry via points or a phase depend on the study
file (how many points, the box they lie in, how many phases), so they are built for the
design when the app is made (:func:`request_bodies`): the OpenAPI schema then states
exactly what the server accepts, and validating a body against it is the server's check.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime
from typing import Annotated, Any, Literal, Self, cast

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    WithJsonSchema,
    create_model,
    field_validator,
    model_validator,
)
from pydantic.config import JsonDict

from app.design import StudyDesign
from app.questionnaire_design import (
    LikertItem,
    MultipleChoiceItem,
    NumberItem,
    QuestionnaireDesign,
    QuestionnaireItem,
    SingleChoiceItem,
)

FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]


def _whole_float_as_int(value: Any) -> Any:
    # JSON Schema's "integer" counts 2.0 as an integer, so a client may send it; "2" and
    # 1.5 stay refused by the strict check after this.
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ViaPointFields(_Body):
    """A via point by the robot's named coordinates; :func:`request_bodies` makes the
    study's model (the pendulum's q, qd; the arm's px, py, pxd, pyd)."""

    def coordinates(self, names: tuple[str, ...]) -> tuple[float, ...]:
        """The point's values in the order of ``names``."""
        values: tuple[float, ...] = tuple(getattr(self, name) for name in names)
        return values


class Point(ViaPointFields):
    q: FiniteFloat = Field(description="angle from the hanging rest position [rad]")
    qd: FiniteFloat = Field(description="angular velocity [rad/s]")


class ParticipantCreate(_Body):
    external_id: str | None = Field(
        default=None,
        min_length=1,
        max_length=128,
        description="The recruiter's participant id (e.g. PROLIFIC_PID); it can start once.",
    )
    consent: StrictBool = Field(
        description="Must be true: no consent, no participation.",
        json_schema_extra={"const": True},
    )
    enrolment_key: str | None = Field(
        default=None,
        min_length=22,
        max_length=128,
        pattern=r"^[A-Za-z0-9_-]+$",
        description="A random key the client makes once per consent (URL-safe base64 of at "
        "least 16 random bytes). Repeating the request with it, when its answer was lost, "
        "gives the same participant a new token (200) instead of a second participant.",
    )
    recruiter_params: dict[
        Annotated[str, Field(max_length=64)], Annotated[str, Field(max_length=256)]
    ] = Field(
        default_factory=dict,
        max_length=16,
        description="The recruiter's other link parameters, e.g. STUDY_ID and SESSION_ID.",
    )

    @field_validator("consent")
    @classmethod
    def _consent_given(cls, value: bool) -> bool:
        if not value:
            raise ValueError("consent must be given (true) to take part in the study")
        return value


class ParticipantCreated(BaseModel):
    token: str
    phase: int
    phases_total: int


class TrialStep(BaseModel):
    """A trial comes now: the phase's via points are to be set and submitted."""

    kind: Literal["trial"] = "trial"
    phase: int
    skill: str
    guided: bool


class QuestionnaireStep(BaseModel):
    """A questionnaire comes now; the next trial waits until it is submitted."""

    kind: Literal["questionnaire"] = "questionnaire"
    name: str
    title: str
    intro: str | None
    items: list[QuestionnaireItem] = Field(
        description="In order; each has a name, a kind (single_choice, multiple_choice, "
        "likert, number, text), its text, whether it is required and the kind's settings."
    )
    draft: dict[str, Any] = Field(description="The answers as last saved, by item name.")


class WaitStep(BaseModel):
    """Between sessions: the next one opens at ``opens_at`` and closes at ``closes_at`` (UTC)."""

    kind: Literal["wait"] = "wait"
    session: int = Field(description="The session to come back for (2, 3, ...).")
    opens_at: datetime
    closes_at: datetime
    return_path: str = Field(
        description="The return link's path (/return/<key>): it signs the participant in "
        "again from any browser."
    )


class ClosedStep(BaseModel):
    """The participant came back after the window of a session whose study closes then."""

    kind: Literal["closed"] = "closed"
    session: int
    closes_at: datetime


class ReplayStep(BaseModel):
    """The replay of a submitted trial comes now: the learnt movement over the target
    (``GET /api/participants/me/trials/{phase}/{trial}/learnt``), until the participant goes
    on (``POST /api/participants/me/trials/{phase}/{trial}/continue``)."""

    kind: Literal["replay"] = "replay"
    phase: int
    trial: int
    skill: str


Step = Annotated[
    TrialStep | QuestionnaireStep | WaitStep | ClosedStep | ReplayStep,
    Field(discriminator="kind"),
]


class ParticipantState(BaseModel):
    phase: int
    phases_total: int
    skill: str
    guided: bool
    completed: bool
    points_per_trial: int
    domain: dict[str, tuple[float, float]] = Field(
        description="Every coordinate of a via point, by name, mapped to its [min, max]: "
        "the pendulum's q and qd, the arm's px, py, pxd and pyd (whose position also lies "
        "within the reach, robot.max_reach)."
    )
    draft: list[dict[str, float]] | None = Field(
        description="The via points as last saved in the current phase (by coordinate "
        "name), or null."
    )
    completion_code: str | None = Field(
        description="Set once the study is completed (or closed to a late return)."
    )
    completion_url: str | None = Field(
        description="The recruiter's completion link, when the study has one and is completed."
    )
    step: Step | None = Field(
        description="What comes now: a trial, a questionnaire, the wait for the next "
        "session, the end of a late return (closed), or the replay of the trial just "
        "submitted (before any of the others, also after the last trial); null once "
        "completed."
    )
    robot: str = Field(description="The learner robot of the study: pendulum or arm.")
    session: int = Field(description="The session the participant is in or waits for.")
    sessions_total: int = Field(description="1 for a study of one sitting.")
    trial: int = Field(description="The trial of the current phase, 1..trials_total.")
    trials_total: int = Field(description="The current phase's trials (1 in the paper's).")
    demonstration: Literal["states", "actions"] = Field(
        description="What the current trial asks for: states (via points the participant "
        "chooses) or actions (set at the study's given states)."
    )
    given_states: list[dict[str, float]] | None = Field(
        description="In an actions trial, the states at which the actions are set (by "
        "coordinate name); null in a states trial."
    )
    action_bound: float | None = Field(
        description="In an actions trial, the bound of an action (the pendulum's |u| <= "
        "u_max, the arm's |F| <= F_max); null in a states trial."
    )
    feedback: list[Literal["score", "optimal_action", "replay"]] = Field(
        description="The feedback the participant gets in the current trial; [] for none "
        "(and once completed)."
    )
    draft_actions: list[Any] | None = Field(
        default=None,
        description="In an actions trial, the actions as last saved, one entry per given "
        "state so far (an action, or null where none was set); null otherwise.",
    )


class ReturnRequest(_Body):
    key: str = Field(
        min_length=1,
        max_length=128,
        description="The key of the return link, or the recruiter's participant id.",
    )


class RobotCoordinate(BaseModel):
    name: str = Field(description="The key of the coordinate in a via point.")
    unit: str = Field(description="Its SI unit, as the API takes it.")
    label: str
    range: tuple[float, float] = Field(description="[min, max] in the study's domain.")
    display_unit: str = Field(description="The unit a page shows it in.")
    display_scale: float = Field(description="Multiply by this to show it in display_unit.")


class RobotDescription(BaseModel):
    """What a page needs to draw the study's robot and let its via points be set."""

    model_config = ConfigDict(extra="allow")

    robot: str
    kind: str = Field(description="How to draw it: pendulum or arm.")
    n_outputs: int
    n_features: int
    duration: float = Field(description="Seconds of a skill's movement.")
    dt: float = Field(description="The simulation's step [s].")
    max_reach: float | None = Field(
        description="The largest distance of the end-effector from the base, for a robot "
        "with a workspace; a via point beyond it is refused (422)."
    )
    coordinates: list[RobotCoordinate]


class ScoreResponse(BaseModel):
    score: float = Field(
        description="The index of the points, in [0, 100]: 100 |det Phibar| for the paper's "
        "pendulum; for another robot 100 (det G / det G*)^(1/s), G = (s/N) Phibar Phibar^T "
        "relative to the machine teacher's optimum G* (SPEC section 6)."
    )


class DemonstrationOutcome(BaseModel):
    next_phase: int | None = Field(
        description="The phase of the next trial (the same phase while its trials go on; "
        "GET /api/participants/me gives the trial); null after the last."
    )
    completed: bool
    completion_code: str | None


QuestionnaireAnswers = Annotated[
    dict[Annotated[str, Field(max_length=48)], Any],
    Field(
        max_length=100,
        description="Answers by item name: an option (single_choice), a list of options "
        "(multiple_choice), a point of the scale (likert), a number, or text; null or "
        "absent for an optional item left unanswered.",
    ),
]


class QuestionnaireAnswersRequest(_Body):
    answers: QuestionnaireAnswers


class QuestionnaireSubmitted(BaseModel):
    name: str
    answers: dict[str, Any] = Field(description="The answers as stored, by item name.")
    submitted_at: datetime


class Trajectory(BaseModel):
    skill: str
    fps: int
    times: list[float] = Field(description="seconds from the start")
    q: list[float] = Field(description="angle [rad] at each time")
    qd: list[float] = Field(description="angular velocity [rad/s] at each time")


class TrajectoryFields(BaseModel):
    """What every robot's trajectory has; :func:`trajectory_model` adds its coordinates."""

    skill: str
    fps: int
    times: list[float] = Field(description="seconds from the start")


def trajectory_model(design: StudyDesign) -> type[BaseModel]:
    """The target trajectory's body for the study's robot: the pendulum's exactly as it
    has been (:class:`Trajectory`); another robot's with one array per coordinate and per
    joint angle (the arm's q1, q2, so that a page draws the links without inverse
    kinematics)."""
    robot = design.robot_model
    if robot.name == "pendulum":
        return Trajectory
    series: dict[str, Any] = {
        c.name: (list[float], Field(description=f"{c.label} [{c.unit}] at each time"))
        for c in robot.coordinates
    }
    for index, joint in enumerate(robot.joint_angles, start=1):
        series[joint] = (list[float], Field(description=f"joint angle {index} [rad] at each time"))
    return create_model(f"{robot.name.capitalize()}Trajectory", __base__=TrajectoryFields, **series)


class ReplayMeasureBody(BaseModel):
    """What the replay says of the learnt movement besides showing it."""

    kind: Literal["e_rmse", "summary"]
    e_rmse: float | None = Field(
        default=None, description='The submission\'s E_RMSE, for kind "e_rmse".'
    )
    verdict: Literal["close", "partly", "far"] | None = Field(
        default=None,
        description='For kind "summary": E_RMSE up to a third of that of a robot staying at '
        'the start ("close"), below it ("partly"), or not ("far", also when diverged).',
    )


def learnt_movement_model(design: StudyDesign) -> type[BaseModel]:
    """The replay's body: the learnt and the target movement of one submitted trial, each
    with the fields of the trajectory endpoint for the study's robot."""
    movement = trajectory_model(design)
    return create_model(
        "LearntMovement",
        phase=(int, ...),
        trial=(int, ...),
        skill=(str, ...),
        fps=(int, ...),
        diverged=(
            bool,
            Field(description="The learnt rollout left the divergence bound and was held."),
        ),
        measure=(
            ReplayMeasureBody | None,
            Field(
                description="What the replay says of the learnt movement, as the phase's "
                "replay_measure chose; null for nothing (the default).",
            ),
        ),
        learnt=(
            movement,
            Field(description="The rollout of the submission's Theta~ from the skill's start."),
        ),
        target=(movement, Field(description="The skill's target movement, as taught.")),
    )


class ReplayContinuedResponse(BaseModel):
    phase: int
    trial: int
    continued_at: datetime
    feedback_seconds: float = Field(
        description="From the trial's submission to going on from its replay [s]."
    )


class ErrorMessage(BaseModel):
    """The body of every other refusal (401, 403, 404, 409, 413, 429...)."""

    detail: str = Field(description="What was refused and why.")


class FieldProblem(BaseModel):
    field: str = Field(description="The field at fault, as in points[0].qd.")
    message: str = Field(description="What is wrong with it.")


class ValidationProblem(BaseModel):
    """The body of every 422 answer (invalid input), from validation or from a service."""

    detail: str = Field(description="Every problem in one line, each naming its field.")
    errors: list[FieldProblem]


ClientEventKind = Literal[
    "page_view", "focus", "blur", "trial_shown", "slider_move", "video_progress"
]
# What a video_progress event must say: how much of the video was played, and up to where.
VIDEO_PROGRESS_SECONDS = ("watched_seconds", "position_seconds")
# The same rule in the schema (JSON Schema's if/then), so that a client knows it too.
_VIDEO_PROGRESS_SCHEMA: JsonDict = {
    "if": {"properties": {"kind": {"const": "video_progress"}}, "required": ["kind"]},
    "then": {
        "required": ["detail"],
        "properties": {
            "detail": {
                "type": "object",
                "required": list(VIDEO_PROGRESS_SECONDS),
                "properties": {
                    key: {"type": "number", "minimum": 0} for key in VIDEO_PROGRESS_SECONDS
                },
            }
        },
    },
}


class _ClientEventBase(_Body):
    model_config = ConfigDict(extra="forbid", json_schema_extra=_VIDEO_PROGRESS_SCHEMA)

    kind: ClientEventKind
    detail: dict[str, Any] | None = Field(
        default=None,
        description="free-form context, at most TEACHLAB_MAX_EVENT_DETAIL_BYTES (4096) bytes "
        "as compact JSON (422 beyond)",
    )

    @field_validator("detail")
    @classmethod
    def _finite_json(cls, value: dict[str, Any] | None) -> dict[str, Any] | None:
        # The event log hashes canonical JSON, which has no NaN or infinity.
        try:
            json.dumps(value, allow_nan=False)
        except ValueError:
            raise ValueError("detail must not contain NaN or infinite numbers") from None
        return value

    @model_validator(mode="after")
    def _video_progress_says_how_much(self) -> Self:
        if self.kind != "video_progress":
            return self
        detail = self.detail or {}
        for key in VIDEO_PROGRESS_SECONDS:
            seconds = detail.get(key)
            if isinstance(seconds, bool) or not isinstance(seconds, int | float) or seconds < 0:
                raise ValueError(
                    f"a video_progress event's detail needs {key}, seconds >= 0, got {seconds!r}"
                )
        return self


class PointsBody(_Body):
    """What a route reads of a body with via points; :func:`request_bodies` subclasses it
    with the study's exact count and bounds."""

    points: list[ViaPointFields]
    trial: int | None = None


class ArmAction(_Body):
    """The arm's action, the force F = (fx, fy) [N]."""

    fx: FiniteFloat
    fy: FiniteFloat


class PhasePointsBody(_Body):
    """What a route reads of a body with a phase, a trial and via points or actions (a
    draft, a submission). In a study without actions phases ``points`` is required and
    ``actions`` absent; :func:`request_bodies` makes the study's model."""

    # In this order (the paper's schema lists its required fields so).
    points: list[ViaPointFields] | None = None
    trial: int | None = None
    phase: int

    def taught_actions(self) -> list[Any] | None:
        """The body's actions: each a number (the pendulum's torque u) or an ArmAction, None
        in a draft where unset; None for a body without them. Read this way because only
        the model of a study with actions phases has the field (the paper's schema stays as
        it was)."""
        actions: list[Any] | None = getattr(self, "actions", None)
        return actions


class OptimalActionFields(_Body):
    """What a route reads of a request for the optimal action at one given state."""

    phase: int
    trial: int | None = None
    index: int
    action: Any


class ClientEventFields(_ClientEventBase):
    """What a route reads of a client event; the study's model bounds the phase."""

    phase: int | None = None


@dataclass(frozen=True)
class RequestBodies:
    """The participant API's request bodies for one study design."""

    enrolment: type[ParticipantCreate]
    point: type[ViaPointFields]
    score: type[PointsBody]
    demonstration: type[PhasePointsBody]
    draft: type[PhasePointsBody]
    client_event: type[ClientEventFields]
    #: The request for the optimal action at a given state; None without actions phases.
    optimal_action: type[OptimalActionFields] | None
    #: The answer to it, its action and the optimal one in the robot's form.
    optimal_action_answer: type[BaseModel] | None
    #: The submission body of each questionnaire, by name.
    questionnaires: dict[str, type[QuestionnaireAnswersRequest]]


def _bounded(low: float, high: float, description: str) -> Any:
    return Annotated[
        float, Field(strict=True, allow_inf_nan=False, ge=low, le=high, description=description)
    ]


def _via_point(design: StudyDesign) -> type[ViaPointFields]:
    """The study's via point: its robot's coordinates, each bounded by the domain.

    The pendulum's is the model it has always been. A robot with a workspace (the arm)
    also refuses a position beyond its reach, which JSON Schema cannot state: the schema
    says it in words and in ``x-max-reach``, and the 422 says why.
    """
    if design.robot == "pendulum":
        (q_low, q_high), (qd_low, qd_high) = design.q_range, design.qd_range
        return create_model(
            "ViaPoint",
            __base__=Point,
            __doc__="A via point inside the study's box.",
            q=(_bounded(q_low, q_high, "angle from the hanging rest position [rad]"), ...),
            qd=(_bounded(qd_low, qd_high, "angular velocity [rad/s]"), ...),
        )
    robot, domain = design.robot_model, design.via_domain
    bounds = domain.bounds()
    fields: dict[str, Any] = {
        c.name: (_bounded(*bounds[c.name], f"{c.label} [{c.unit}]"), ...) for c in robot.coordinates
    }
    names = robot.coordinate_names
    extra: JsonDict = {}
    doc = f"A via point of the {robot.name} inside the study's domain."
    if domain.max_reach is not None:
        extra["x-max-reach"] = domain.max_reach
        doc += (
            f" Its position is also within the reach: |({names[0]}, {names[1]})| <= "
            f"{domain.max_reach:g} m, else 422."
        )

    class ViaPointInReach(ViaPointFields):
        # The schema's extension is the model's own config, so it sits on this base.
        model_config = ConfigDict(extra="forbid", json_schema_extra=extra)

        @model_validator(mode="after")
        def _within_reach(self) -> Self:
            reason = robot.violation(self.coordinates(names), domain)
            if reason is not None:
                raise ValueError(f"outside the reachable workspace: {reason}")
            return self

    return create_model("ViaPoint", __base__=ViaPointInReach, __doc__=doc, **fields)


def request_bodies(design: StudyDesign) -> RequestBodies:
    """The bodies that carry via points or a phase, exact for ``design``.

    Exactly ``points_per_trial`` points, each inside the study's domain (the pendulum's
    box ``q in [-pi, pi]``, ``qd in [-V, V]``), and a phase in ``1..phases_total``: a body
    outside them is a 422 naming the field, and the schema says so (minItems, maxItems,
    minimum, maximum).
    """
    point = _via_point(design)
    count = design.points_per_trial
    points = Annotated[
        list[point],  # type: ignore[valid-type]  # a model made for the study, at run time
        Field(min_length=count, max_length=count, description=f"exactly {count} via points"),
    ]
    phase = Annotated[
        int,
        Field(
            strict=True,
            ge=1,
            le=design.phases_total,
            description=f"the phase, 1..{design.phases_total}",
        ),
        # After the Field: pydantic would not write the bounds into the schema otherwise.
        BeforeValidator(_whole_float_as_int),
    ]
    most_trials = max(p.trials for p in design.phases)
    trial = Annotated[
        int | None,
        Field(
            strict=True,
            ge=1,
            le=most_trials,
            description="the trial of the phase, 1..its trials; may be left out where the "
            "phase has one trial, required where it has several (else 422)"
            + ("" if most_trials == 1 else f"; the study's phases have up to {most_trials}"),
        ),
        BeforeValidator(_whole_float_as_int),
    ]
    taught: dict[str, Any] = {"points": (points, ...)}
    drafted: dict[str, Any] = {"points": (points, ...)}
    actions = ActionsSchema.of(design)
    if actions is not None:
        # A study with actions phases: a trial takes one or the other (the service says
        # which, with a 422 for the other).
        either = "; a states trial takes points, an actions trial actions"
        taught = {
            "points": (points | None, Field(default=None, description=f"via points{either}")),
            "actions": (actions.submitted, None),
        }
        drafted = {"points": (points | None, None), "actions": (actions.drafted, None)}
    optimal_action, optimal_answer = (
        (None, None) if actions is None else actions.reveal(design, phase, trial)
    )
    # In a study with actions phases what a body holds depends on its phase.
    taught_base: type[Any] = PhasePointsBody
    drafted_base: type[Any] = PhasePointsBody
    if actions is not None:
        taught_base = _with_phase_rules(PhasePointsBody, design, "demonstration")
        drafted_base = _with_phase_rules(PhasePointsBody, design, "draft")
    return RequestBodies(
        enrolment=_enrolment_body(design),
        point=point,
        score=create_model(
            "ScoreRequest", __base__=PointsBody, points=(points, ...), trial=(trial, None)
        ),
        demonstration=create_model(
            "DemonstrationRequest",
            __base__=taught_base,
            phase=(phase, ...),
            trial=(trial, None),
            **taught,
        ),
        draft=create_model(
            "DraftRequest",
            __base__=drafted_base,
            phase=(phase, ...),
            trial=(trial, None),
            **drafted,
        ),
        optimal_action=optimal_action,
        optimal_action_answer=optimal_answer,
        client_event=create_model(
            "ClientEvent", __base__=ClientEventFields, phase=(phase | None, None)
        ),
        questionnaires={q.name: _questionnaire_body(q) for q in design.questionnaires},
    )


def action_item_schema(design: StudyDesign, bound: float) -> JsonDict:
    """The JSON Schema of one action of ``design``'s robot within ``bound``: the torque u,
    or the force {fx, fy} (its norm bound, which JSON Schema cannot state, in
    ``x-max-norm`` and in words)."""
    robot = design.robot_model
    if robot.n_outputs == 1:
        return {
            "type": "number",
            "minimum": -bound,
            "maximum": bound,
            "description": f"the torque {robot.action_names[0]} [{robot.action_unit}], "
            f"|{robot.action_symbol}| <= {robot.action_bound_key} = {bound:g}",
        }
    return {
        "type": "object",
        "properties": {
            name: {"type": "number", "minimum": -bound, "maximum": bound}
            for name in robot.action_names
        },
        "required": list(robot.action_names),
        "additionalProperties": False,
        "x-max-norm": bound,
        "description": f"the force ({', '.join(robot.action_names)}) [{robot.action_unit}], "
        f"|{robot.action_symbol}| <= {robot.action_bound_key} = {bound:g}",
    }


BodyKind = Literal["demonstration", "draft", "optimal_action"]


def phase_rules(design: StudyDesign, body: BodyKind) -> list[JsonDict]:
    """What a body of a study with actions phases must hold in each phase, as JSON Schema
    ``if phase is k then ...``: the trial within the phase's trials (required where it has
    several); in a states phase the points and no actions; in an actions phase its own
    count of actions within its own bound (a draft: at most that many, null for one unset),
    no points, and an ``index`` of one of its given states."""
    rules: list[JsonDict] = []
    for number, phase in enumerate(design.phases, start=1):
        # "maximum" leaves null alone: a phase of one trial may leave it out or null.
        trial: JsonDict = {"maximum": phase.trials}
        if phase.trials > 1:
            trial = {"type": "integer", "maximum": phase.trials}
        then: dict[str, Any] = {"properties": {"trial": trial}}
        if phase.trials > 1:
            then["required"] = ["trial"]
        properties = then["properties"]
        required: list[str] = then.setdefault("required", [])
        if phase.demonstration == "states":
            if body == "optimal_action":
                rules.append(_if_phase(number, then))
                continue
            required.append("points")
            properties["points"] = {"type": "array"}
            properties["actions"] = {"type": "null"}
        else:
            count = len(phase.given_states or ())
            item = action_item_schema(design, phase.action_bound or 0.0)
            if body == "optimal_action":
                properties["index"] = {"maximum": count - 1}
                properties["action"] = item
            else:
                properties["points"] = {"type": "null"}
                if body == "demonstration":
                    required.append("actions")
                    properties["actions"] = {
                        "type": "array",
                        "minItems": count,
                        "maxItems": count,
                        "items": item,
                    }
                else:
                    properties["actions"] = {
                        "anyOf": [
                            {
                                "type": "array",
                                "maxItems": count,
                                "items": {"anyOf": [item, {"type": "null"}]},
                            },
                            {"type": "null"},
                        ]
                    }
        if not required:
            del then["required"]
        rules.append(_if_phase(number, then))
    return rules


def _if_phase(number: int, then: JsonDict) -> JsonDict:
    return {
        "if": {"properties": {"phase": {"const": number}}, "required": ["phase"]},
        "then": then,
    }


def _with_phase_rules(base: type[_Body], design: StudyDesign, body: BodyKind) -> type[Any]:
    """``base`` whose schema also states :func:`phase_rules` (the service checks them, so
    that a 422 says what the phase takes)."""
    rules = phase_rules(design, body)

    def state_rules(schema: dict[str, Any]) -> None:
        schema["allOf"] = rules

    config = ConfigDict(extra="forbid", json_schema_extra=state_rules)
    return type(base.__name__, (base,), {"model_config": config})


@dataclass(frozen=True)
class ActionsSchema:
    """The types of a study's actions in the API: a number (the pendulum's torque u) or
    ``{"fx", "fy"}`` (the arm's force), as many as the given states, each within the bound.

    The bound is stated in the schema but checked by the service (``validate_actions``),
    whose 422 says by how much an action exceeds it; the arm's |F| <= F_max, which JSON
    Schema cannot state, is in ``x-max-norm`` and in words.
    """

    submitted: Any
    drafted: Any
    answer: Any
    index: Any

    @classmethod
    def of(cls, design: StudyDesign) -> ActionsSchema | None:
        phases = [p for p in design.phases if p.demonstration == "actions"]
        if not phases:
            return None
        bound = max(p.action_bound or 0.0 for p in phases)
        counts = sorted({len(p.given_states or ()) for p in phases})
        robot = design.robot_model
        action_schema = action_item_schema(design, bound)
        if robot.n_outputs == 1:
            action: Any = Annotated[FiniteFloat, WithJsonSchema(action_schema)]
            answer: Any = float
        else:
            action = Annotated[ArmAction, WithJsonSchema(action_schema)]
            answer = ArmAction
        count_text = " or ".join(str(c) for c in counts)
        submitted = Annotated[
            list[action] | None,
            Field(
                min_length=counts[0],
                max_length=counts[-1],
                description=f"one action per given state of the trial ({count_text})",
            ),
        ]
        drafted = Annotated[
            list[action | None] | None,
            Field(
                max_length=counts[-1],
                description="the actions set so far, one per given state (null where unset)",
            ),
        ]
        index = Annotated[
            int,
            Field(
                strict=True,
                ge=0,
                le=counts[-1] - 1,
                description="the given state, 0-based in the trial's given_states",
            ),
            BeforeValidator(_whole_float_as_int),
        ]
        return cls(submitted=submitted, drafted=drafted, answer=(action, answer), index=index)

    def reveal(
        self, design: StudyDesign, phase: Any, trial: Any
    ) -> tuple[type[OptimalActionFields], type[BaseModel]]:
        """The optimal-action request and its answer for the study."""
        action, answer = self.answer
        request = create_model(
            "OptimalActionRequest",
            __base__=_with_phase_rules(OptimalActionFields, design, "optimal_action"),
            phase=(phase, ...),
            trial=(trial, None),
            index=(self.index, ...),
            action=(action, Field(description="the action confirmed at the given state")),
        )
        response = create_model(
            "OptimalActionAnswer",
            index=(int, ...),
            action=(answer, Field(description="the action as confirmed (the first one)")),
            optimal=(
                answer,
                Field(description="the skill's own action Theta* phi(x) at the given state"),
            ),
        )
        return cast(type[OptimalActionFields], request), response


def _answer_schema(item: QuestionnaireItem) -> JsonDict:
    """The JSON Schema of an answer to ``item``, as the service checks it."""
    schema: JsonDict
    if isinstance(item, SingleChoiceItem):
        schema = {"type": "string", "enum": list(item.options)}
    elif isinstance(item, MultipleChoiceItem):
        schema = {
            "type": "array",
            "items": {"type": "string", "enum": list(item.options)},
            "uniqueItems": True,
            "minItems": 1 if item.required else 0,
            "maxItems": len(item.options),
        }
    elif isinstance(item, LikertItem):
        schema = {"type": "integer", "enum": list(item.values)}
    elif isinstance(item, NumberItem):
        kind = "integer" if item.integer else "number"
        schema = {"type": kind, "minimum": item.min, "maximum": item.max}
    else:
        # A required text must hold more than white space.
        schema = {"type": "string", "maxLength": item.max_length}
        if item.required:
            schema["pattern"] = r"\S"
    if not item.required:
        schema = {"anyOf": [schema, {"type": "null"}]}
    return {**schema, "description": item.text}


def _questionnaire_body(questionnaire: QuestionnaireDesign) -> type[QuestionnaireAnswersRequest]:
    """The submission body of ``questionnaire``: each item's answer with its type.

    The schema is exact; the service checks the answers itself (app.services.questionnaires),
    so that a 422 names the item and says what it takes.
    """
    answers: JsonDict = {
        "type": "object",
        "properties": {item.name: _answer_schema(item) for item in questionnaire.items},
        "required": [item.name for item in questionnaire.items if item.required],
        "additionalProperties": False,
        "description": f"The answers to {questionnaire.title!r}, by item name.",
    }
    exact = Annotated[dict[str, Any], WithJsonSchema(answers)]
    name = "".join(part.title() for part in questionnaire.name.split("_"))
    return create_model(
        f"{name}Answers", __base__=QuestionnaireAnswersRequest, answers=(exact, ...)
    )


def _enrolment_body(design: StudyDesign) -> type[ParticipantCreate]:
    """:class:`ParticipantCreate` whose schema states the study's rules for recruiter ids.

    The service checks them (``StudyDesign.external_id_problem``, with its message); the
    schema says the same: the id required when ``require_external_id``, and matching the
    whole of ``external_id_pattern``.
    """

    def state_recruiter_rules(schema: dict[str, Any]) -> None:
        external_id = schema["properties"]["external_id"]
        text = next(option for option in external_id.pop("anyOf") if option["type"] == "string")
        if design.external_id_pattern is not None:
            text["pattern"] = f"^(?:{design.external_id_pattern})$"
        if design.require_external_id:
            external_id.pop("default", None)
            schema["required"] = [*schema.get("required", []), "external_id"]
            external_id.update(text)
        else:
            external_id["anyOf"] = [text, {"type": "null"}]

    # Named as its base, whose place it takes in the schema.
    config = ConfigDict(extra="forbid", json_schema_extra=state_recruiter_rules)
    return type("ParticipantCreate", (ParticipantCreate,), {"model_config": config})
