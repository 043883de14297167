"""A trial: checking the via points, the score of a guided trial, and the submission.

On submission the server does the work of SPEC section 4: noise eps drawn from the
participant's own generator ``default_rng([noise_seed, phase])``, then
``app.teaching.evaluate_demonstration`` (learner, rollouts, |det Phibar|, score, E_RMSE,
E_l2). Everything it needs and everything it gives is stored, so that a result can be
recomputed from the database alone. The simulation runs outside any transaction, so
other participants are not held up by the write lock while it runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import bindparam, case, func, select
from sqlalchemy.orm import Session

from app.db import begin_durable
from app.design import StudyDesign
from app.models import Event, Participant, Submission
from app.services.errors import InvalidInput
from app.services.events import append_event
from app.services.protocol import (
    advance,
    current_phase_design,
    is_guided_now,
    mark_seen,
    mark_seen_after_reading,
    next_phase_after,
    require_current_phase,
    require_guided,
)
from app.services.questionnaires import require_no_questionnaire_due
from app.services.sessions import open_next_session, require_session_open
from app.session_design import SessionPlan
from app.teaching import (
    PendulumFeatures,
    Skill,
    evaluate_demonstration,
    teacher_actions,
    teaching_index,
    teaching_score,
)

# The learner's ridge parameter (SPEC section 1).
RIDGE_LAMBDA = 1e-6

Points = Sequence[Sequence[float]] | NDArray[np.float64]
"""Via points, each its coordinates in the robot's order ((q, qd) for the pendulum)."""


def validate_points(points: Points, design: StudyDesign) -> None:
    """Exactly ``points_per_trial`` points, each finite and inside the study's domain (for
    the arm also within its reach)."""
    if len(points) != design.points_per_trial:
        raise InvalidInput(
            "points", f"expected exactly {design.points_per_trial} points, got {len(points)}"
        )
    names = design.coordinate_names
    bounds = design.via_domain.bounds()
    for index, point in enumerate(points):
        if len(point) != len(names):
            raise InvalidInput(f"points[{index}]", f"a via point gives {', '.join(names)}")
        for name, value in zip(names, point, strict=True):
            low, high = bounds[name]
            if not (math.isfinite(value) and low <= value <= high):
                raise InvalidInput(
                    f"points[{index}].{name}",
                    f"must be a number in [{low:.6g}, {high:.6g}], got {value}",
                )
        if design.robot != "pendulum":
            reason = design.robot_model.violation(point, design.via_domain)
            if reason is not None:
                raise InvalidInput(f"points[{index}]", f"outside the reachable workspace: {reason}")


def points_score(points: Points, design: StudyDesign) -> float:
    """The score a guided participant sees: 100 |det Phibar| for the paper's pendulum, the
    index relative to the machine teacher's optimum (SPEC section 6) for another robot."""
    states = np.asarray(points, dtype=float)
    if design.robot == "pendulum":
        return teaching_score(states, v_max=design.v_max)
    return teaching_index(design.robot_model, states, design.via_domain)


def score_points(
    session: Session, participant: Participant, design: StudyDesign, points: Points, now: datetime
) -> float:
    """100 |det Phibar| of ``points``, only in a guided trial; every request is logged.

    ``participant`` was read in this writing transaction (``authenticate``).
    """
    validate_points(points, design)
    require_guided(participant, design)
    require_no_questionnaire_due(session, participant, design)
    require_session_open(session, participant, design)
    score = points_score(points, design)
    append_event(
        session,
        participant_id=participant.id,
        kind="score_check",
        phase=participant.current_phase,
        payload={"points": [list(point) for point in points], "score": score},
        created_at=now,
    )
    mark_seen(session, participant, design, now)
    session.commit()
    return score


def draw_noise(
    noise_seed: int, phase: int, skill: Skill, points: Points, sigma: float, session: int = 1
) -> list[float] | list[list[float]]:
    """The eps_i of the teacher's actions in ``phase``: the participant's own stream.

    One number per point for the pendulum (as it has always been drawn); for a robot with
    several outputs one row per point, eps_i ~ N(0, sigma^2 I). A return visit (``session``
    2, 3, ...) draws from a stream of its own, ``default_rng([noise_seed, phase, session])``;
    session 1 keeps the one-sitting stream.
    """
    entropy = [noise_seed, phase] if session == 1 else [noise_seed, phase, session]
    rng = np.random.default_rng(entropy)
    if skill.robot == "pendulum":
        features = PendulumFeatures().transform(np.asarray(points, dtype=float))
        _, eps = teacher_actions(np.asarray(skill.theta_star), features, sigma, rng)
        return [float(value) for value in eps]
    features = skill.robot_model.features(np.asarray(points, dtype=float))
    _, eps = teacher_actions(skill.theta_star_matrix, features, sigma, rng)
    return [[float(value) for value in row] for row in eps]


@dataclass(frozen=True)
class SubmissionOutcome:
    next_phase: int | None
    completed: bool
    completion_code: str | None
    created: bool  # False for a repeat of a phase already submitted


def _outcome(
    submission: Submission, participant: Participant, design: StudyDesign, *, created: bool
) -> SubmissionOutcome:
    following = next_phase_after(submission.phase, design)
    # Questionnaires at the end stand between the last phase and completion.
    completed = following is None and not design.has_end_questionnaires
    return SubmissionOutcome(
        next_phase=following,
        completed=completed,
        completion_code=participant.completion_code if completed else None,
        created=created,
    )


# Built once (constructing a statement costs more than running it on SQLite).
_SUBMISSION_OF_PHASE = select(Submission).where(
    Submission.participant_id == bindparam("participant_id"),
    Submission.phase == bindparam("phase"),
)
# Reloads the participant's row into the identity map (their phase may have moved on).
_PARTICIPANT_FOR_UPDATE = (
    select(Participant)
    .where(Participant.id == bindparam("participant_id"))
    .with_for_update()
    .execution_options(populate_existing=True)
)
_FIRST_SHOWN_AND_MOVED = select(
    func.min(case((Event.kind == "trial_shown", Event.created_at))),
    func.min(case((Event.kind == "slider_move", Event.created_at))),
).where(
    Event.participant_id == bindparam("participant_id"),
    Event.phase == bindparam("phase"),
    Event.kind.in_(("trial_shown", "slider_move")),
)


def _existing(session: Session, participant: Participant, phase: int) -> Submission | None:
    return session.scalar(_SUBMISSION_OF_PHASE, {"participant_id": participant.id, "phase": phase})


def _first_shown_and_moved(
    session: Session, participant: Participant, phase: int
) -> tuple[datetime | None, datetime | None]:
    """When the phase's trial was first displayed and a slider first moved, if ever."""
    shown_at, first_move_at = session.execute(
        _FIRST_SHOWN_AND_MOVED, {"participant_id": participant.id, "phase": phase}
    ).one()
    return shown_at, first_move_at


def _seconds_since(start: datetime | None, end: datetime) -> float | None:
    return None if start is None else (end - start).total_seconds()


def submit_demonstration(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    *,
    phase: int,
    points: Points,
    now: datetime,
) -> SubmissionOutcome:
    """Store the one submission of ``phase`` and advance; a repeat returns the first outcome.

    ``participant`` was read in a reading transaction (``begin_reading``, then
    ``authenticate``), which this ends before the simulation; the checks are repeated in
    the writing transaction that stores the result, so no lock is held while it runs.
    """
    validate_points(points, design)
    existing = _existing(session, participant, phase)
    if existing is not None:
        session.commit()
        mark_seen_after_reading(session, participant, design, now)
        return _outcome(existing, participant, design, created=False)
    require_current_phase(participant, phase)
    require_no_questionnaire_due(session, participant, design)
    require_session_open(session, participant, design)
    skill_name = current_phase_design(participant, design).skill
    guided = is_guided_now(participant, design)
    visit = SessionPlan.of(design).session_of(phase)
    session.commit()

    skill = design.skill(skill_name)
    noise = draw_noise(participant.noise_seed, phase, skill, points, design.sigma, visit)
    result = evaluate_demonstration(
        skill,
        np.asarray(points, dtype=float),
        np.asarray(noise),
        v_max=design.v_max,
        lam=RIDGE_LAMBDA,
        domain=None if skill.robot == "pendulum" else design.via_domain,
    )
    theta_rows = np.reshape(result.theta, (-1, len(result.phi))).tolist()
    pendulum = skill.robot == "pendulum"

    # Fresh, and row-locked on PostgreSQL (SQLite's BEGIN IMMEDIATE already serialises
    # writers): another tab may have submitted this phase while the simulation ran. The
    # answer tells the participant the submission is saved: its commit is durable.
    begin_durable(session)
    participant = session.scalars(_PARTICIPANT_FOR_UPDATE, {"participant_id": participant.id}).one()
    existing = _existing(session, participant, phase)
    if existing is not None:  # a concurrent copy of this request got there first
        mark_seen(session, participant, design, now)
        session.commit()
        return _outcome(existing, participant, design, created=False)
    require_current_phase(participant, phase)
    require_no_questionnaire_due(session, participant, design)
    require_session_open(session, participant, design)
    shown_at, first_move_at = _first_shown_and_moved(session, participant, phase)
    submission = Submission(
        participant_id=participant.id,
        phase=phase,
        session=visit,
        skill=skill_name,
        target={
            "theta_star": skill.theta_star_matrix.tolist(),
            "x0": list(skill.x0),
            "duration": skill.duration,
        },
        robot=skill.robot,
        guided=guided,
        points=[[float(value) for value in point] for point in points],
        noise=noise,
        sigma=design.sigma,
        v_max=design.v_max,
        domain={name: list(bounds) for name, bounds in design.via_domain.bounds().items()},
        lam=RIDGE_LAMBDA,
        phi=result.phi,
        phibar=result.phibar,
        abs_det_phibar=result.abs_det_phibar,
        score=result.score,
        theta=theta_rows,
        theta_k=result.theta[0] if pendulum else None,
        theta_d=result.theta[1] if pendulum else None,
        e_rmse=result.e_rmse,
        e_l2=result.e_l2,
        diverged=result.diverged,
        shown_at=shown_at,
        first_move_at=first_move_at,
        submitted_at=now,
        seconds_from_display=_seconds_since(shown_at, now),
        seconds_from_first_move=_seconds_since(first_move_at, now),
    )
    session.add(submission)
    session.flush()
    append_event(
        session,
        participant_id=participant.id,
        kind="submission",
        phase=phase,
        # No score here: outside a guided trial it must appear in no log.
        payload={"submission_id": submission.id, "points": submission.points},
        created_at=now,
    )
    advance(participant, design, now)
    if not design.questionnaires_after(phase):
        open_next_session(session, participant, design, phase, now)
    mark_seen(session, participant, design, now)
    if participant.completed_at is not None:
        append_event(
            session,
            participant_id=participant.id,
            kind="completed",
            phase=phase,
            payload=None,
            created_at=now,
        )
    session.commit()
    return _outcome(submission, participant, design, created=True)
