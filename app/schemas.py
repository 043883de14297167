"""Request and response bodies of the participant API.

Numbers are strict: a string such as ``"1.5"`` is refused rather than converted, and NaN or
infinity never gets in. Checks that depend on the study (the number of points, the box)
are made by the services against the study design and reported the same way, as a 422
naming the field.
"""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, field_validator, model_validator

FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
PhaseNumber = Annotated[int, Field(strict=True, ge=1, le=1000)]
# A generous ceiling: the study file decides the exact number (points_per_trial).
MAX_POINTS = 20


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Point(_Body):
    q: FiniteFloat = Field(description="angle from the hanging rest position [rad]")
    qd: FiniteFloat = Field(description="angular velocity [rad/s]")


Points = Annotated[list[Point], Field(min_length=1, max_length=MAX_POINTS)]


class ParticipantCreate(_Body):
    external_id: str | None = Field(
        default=None,
        min_length=1,
        max_length=128,
        description="The recruiter's participant id (e.g. PROLIFIC_PID); it can start once.",
    )
    consent: StrictBool = Field(description="Must be true: no consent, no participation.")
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


class Domain(BaseModel):
    q: tuple[float, float]
    qd: tuple[float, float]


class ParticipantState(BaseModel):
    phase: int
    phases_total: int
    skill: str
    guided: bool
    completed: bool
    points_per_trial: int
    domain: Domain
    draft: list[Point] | None = Field(
        description="The sliders as last saved in the current phase, or null."
    )
    completion_code: str | None = Field(description="Set once the study is completed.")
    completion_url: str | None = Field(
        description="The recruiter's completion link, when the study has one and is completed."
    )


class ScoreRequest(_Body):
    points: Points


class ScoreResponse(BaseModel):
    score: float = Field(description="100 |det Phibar| of the points, in [0, 100].")


class DemonstrationRequest(_Body):
    phase: PhaseNumber
    points: Points


class DemonstrationOutcome(BaseModel):
    next_phase: int | None
    completed: bool
    completion_code: str | None


class DraftRequest(_Body):
    phase: PhaseNumber
    points: Points


ClientEventKind = Literal[
    "page_view", "focus", "blur", "trial_shown", "slider_move", "video_progress"
]
# What a video_progress event must say: how much of the video was played, and up to where.
VIDEO_PROGRESS_SECONDS = ("watched_seconds", "position_seconds")


class ClientEvent(_Body):
    kind: ClientEventKind
    phase: PhaseNumber | None = None
    detail: dict[str, Any] | None = Field(default=None, description="free-form context")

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
    def _video_progress_says_how_much(self) -> ClientEvent:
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


class Trajectory(BaseModel):
    skill: str
    fps: int
    times: list[float] = Field(description="seconds from the start")
    q: list[float] = Field(description="angle [rad] at each time")
    qd: list[float] = Field(description="angular velocity [rad/s] at each time")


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
