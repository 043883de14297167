"""Response bodies of the experimenter's JSON API (``/api/admin/...``).

The services answer with their own dataclasses and dicts (``app.services.dashboard``,
``app.analysis``); these models are what the API promises about them. FastAPI validates
every answer against its model, so the OpenAPI schema and the bodies cannot drift apart
without a request failing in the tests.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

Status = Literal["completed", "active", "dropped_out", "waiting", "overdue", "closed"]


# --- GET /api/admin/progress -----------------------------------------------------------


class Counts(BaseModel):
    participants: int
    completed: int
    active: int = Field(description="Unfinished and seen within the inactivity timeout.")
    dropped_out: int = Field(
        description="Unfinished, silent for longer than the timeout, and not between sessions."
    )


class SessionCounts(Counts):
    """The counts of a study with sessions (``[[sessions]]``): who is between them, too."""

    waiting: int = Field(description="Finished a session; the next is not open yet, or due.")
    overdue: int = Field(description="The next session's window passed; a late one may go on.")
    closed: int = Field(description="Past the window of a study that closes then.")


class PhaseProgress(BaseModel):
    phase: int
    skill: str
    guided_groups: list[str]
    in_phase: dict[str, int] = Field(description="Active participants in the phase, by group.")
    submitted: dict[str, int] = Field(description="Submissions of the phase, by group.")


class RecentParticipant(BaseModel):
    id: int
    external_id: str | None
    group: str
    phase: int
    status: Status
    last_seen_at: datetime


class Progress(BaseModel):
    """Participants by group and phase, and the most recently seen ones."""

    generated_at: datetime
    inactivity_timeout_minutes: float
    groups: list[str]
    # SessionCounts first: a study without sessions has none of its fields, so Counts.
    totals: SessionCounts | Counts
    by_group: dict[str, SessionCounts | Counts]
    phases: list[PhaseProgress]
    recent: list[RecentParticipant]


# --- GET /api/admin/results ------------------------------------------------------------


class MeasureCell(BaseModel):
    group: str
    n: int
    mean: float | None = Field(description="None without submissions.")
    sd: float | None = Field(description="Sample sd (ddof = 1); None for fewer than two.")
    n_diverged: int


class PhaseResults(BaseModel):
    phase: int
    skill: str
    measures: dict[str, list[MeasureCell]] = Field(description="By measure, one cell a group.")
    trial: int | None = Field(
        default=None,
        description="The trial, in a phase of several trials (an entry per trial); left out "
        "in a phase of one.",
    )


class Results(BaseModel):
    """|det Phibar| and E_RMSE so far, per phase, group and measure."""

    groups: list[str]
    measures: dict[str, str] = Field(description="Each measure's key and its label.")
    n_submissions: int
    n_diverged: int
    phases: list[PhaseResults]


# --- GET /api/admin/participants/{id} --------------------------------------------------


class ParticipantRecord(BaseModel):
    id: int
    external_id: str | None
    recruiter_params: dict[str, str]
    group: str
    current_phase: int
    phases_total: int
    status: Status
    assigned_at: datetime
    created_at: datetime
    consented_at: datetime
    last_seen_at: datetime
    completed_at: datetime | None
    completion_code: str | None
    preview: bool = Field(description="A preview the experimenter started from the dashboard.")


class Theta(BaseModel):
    k: float
    d: float


class SubmissionDetail(BaseModel):
    phase: int
    trial: int = Field(description="The trial of the phase (1 where a phase has one).")
    session: int = Field(description="The visit the trial was made in (1: the first).")
    skill: str
    guided: bool
    demonstration: Literal["states", "actions"] = Field(
        description="states: via points the learner was taught with the teacher's noise; "
        "actions: the participant's actions at the phase's given states."
    )
    points: list[dict[str, float]] = Field(
        description="The via points by the robot's coordinate names: the pendulum's q, qd; "
        "the arm's px, py, pxd, pyd (in an actions trial, the given states)."
    )
    actions: list[float] | list[dict[str, float]] | None = Field(
        description="In an actions trial, the action set at each given state, as the "
        "participant API takes them (the pendulum's torque; the arm's fx, fy); else null."
    )
    action_bound: float | None = Field(
        description="The bound |action| <= action_bound of an actions trial; else null."
    )
    noise: list[float] | list[list[float]] | None = Field(
        description="The teacher's noise eps_i: one per point (pendulum), or one row of "
        "outputs per point (arm); null in an actions trial, whose actions are taught as set."
    )
    abs_det_phibar: float
    score: float | None = Field(
        description="The index: 100 |det Phibar| (the arm's 100 (det G / det G*)^(1/s), "
        "relative to the optimum); null in an actions trial, which has no score."
    )
    theta: Theta | list[list[float]] = Field(
        description="The learnt parameters theta~: (k, d) for the pendulum, Theta~ row by "
        "row (2 x 5) for the arm."
    )
    e_rmse: float
    e_l2: float
    diverged: bool
    shown_at: datetime | None
    first_move_at: datetime | None
    submitted_at: datetime
    seconds_from_display: float | None
    seconds_from_first_move: float | None


class ScoreCheck(BaseModel):
    phase: int
    created_at: datetime
    points: list[list[float]] = Field(
        description="Each point checked, its coordinates in the robot's order: (q, qd) for "
        "the pendulum, (px, py, pxd, pyd) for the arm."
    )
    score: float


class EventRecord(BaseModel):
    kind: str
    phase: int | None
    created_at: datetime
    payload: dict[str, Any] | None


class ParticipantDetail(BaseModel):
    """A participant's record, submissions, every score check in order and their events."""

    participant: ParticipantRecord
    submissions: list[SubmissionDetail]
    score_checks: list[ScoreCheck]
    events: list[EventRecord]
    events_truncated: bool = Field(description="Whether only the first events are listed.")


# --- GET /api/admin/analysis (SPEC section 5) ------------------------------------------


class Summary(BaseModel):
    n: int
    mean: float | None
    sd: float | None


class Outlier(BaseModel):
    participant_id: str
    value: float


class GroupSample(BaseModel):
    group: str
    summary: Summary = Field(description="Of the values kept after the outlier rule.")
    removed: list[Outlier]
    n_missing: int
    n_diverged: int


class TwoSampleTest(BaseModel):
    """Target minus control: Student's and Welch's t-tests, Cohen's d, the 95% CI."""

    mean_difference: float
    t: float | None
    df: float
    p: float | None
    welch_t: float | None
    welch_df: float | None
    welch_p: float | None
    cohens_d: float | None
    ci_low: float | None
    ci_high: float | None
    stars: str


class Contrast(BaseModel):
    name: str
    label: str
    measure: str
    skill: str
    earlier: int | None = Field(description="None for a level (a baseline check).")
    later: int
    samples: list[GroupSample]
    test: TwoSampleTest | None
    earlier_trial: int | None = Field(
        default=None, description="The trial of phase `earlier`; left out when it is 1."
    )
    later_trial: int | None = Field(
        default=None, description="The trial of phase `later`; left out when it is 1."
    )


class PhaseSummary(BaseModel):
    phase: int
    skill: str
    group: str
    measure: str
    summary: Summary
    n_diverged: int


class CurvePoint(BaseModel):
    trial: int
    group: str
    summary: Summary = Field(description="Of every submission of the trial, no outlier rule.")
    n_diverged: int


class LearningCurve(BaseModel):
    """A measure by trial of a phase of several trials, per group."""

    phase: int
    skill: str
    measure: str
    trials: int
    points: list[CurvePoint] = Field(description="Trial 1 first; within a trial, each group.")


class Analysis(BaseModel):
    """The analysis of SPEC section 5 over the live data."""

    groups: list[str]
    n_participants: dict[str, int]
    n_diverged: int
    phases: list[PhaseSummary]
    baselines: list[Contrast]
    comparisons: list[Contrast]
    learning_curves: list[LearningCurve] | None = Field(
        default=None,
        description="One per phase of several trials and measure that applies to it; left "
        "out for a study of one trial per phase. `phases` holds the phases of one trial.",
    )
