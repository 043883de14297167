"""A trial: checking the via points, the score of a guided trial, and the submission.

On submission the server does the work of SPEC section 4: noise eps drawn from the
participant's own generator ``default_rng([noise_seed, phase])`` (:func:`noise_entropy` for
return visits and a phase's later trials), then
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
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import bindparam, case, func, select
from sqlalchemy.orm import Session

from app.db import begin_durable
from app.design import StudyDesign
from app.models import Event, Participant, Submission
from app.services.actions import (
    Action,
    checked_actions,
    given_states,
    require_actions_trial,
    require_confirmed_actions,
)
from app.services.errors import InvalidInput
from app.services.events import append_event
from app.services.protocol import (
    advance,
    current_phase_design,
    feedback_now,
    mark_seen,
    mark_seen_after_reading,
    next_trial_after,
    require_current_trial,
    require_guided,
    reread_for_writing,
    resolve_trial,
)
from app.services.questionnaires import require_no_questionnaire_due
from app.services.sessions import open_next_session, require_session_open
from app.session_design import SessionPlan
from app.teaching import (
    ActionDemonstrationResult,
    DemonstrationResult,
    PendulumFeatures,
    Skill,
    evaluate_actions,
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
    index 100 (det G / det G*)^(1/s) relative to the machine teacher's optimum (SPEC
    section 6) for another robot."""
    states = np.asarray(points, dtype=float)
    if design.robot == "pendulum":
        return teaching_score(states, v_max=design.v_max)
    return teaching_index(design.robot_model, states, design.via_domain)


def score_points(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    points: Points,
    now: datetime,
    trial: int | None = None,
) -> float:
    """The index of ``points`` (:func:`points_score`), only in a guided trial; every
    request is logged.

    ``trial`` is the trial the page scores (required where the current phase has several:
    a page left open on an earlier trial gets a 409, not another trial's score).
    ``participant`` was read in a reading transaction (``begin_reading``, then
    ``authenticate``), in which the points are checked and scored; this ends it, and the
    writing transaction that logs the check holds the write lock only to check the
    participant's trial again and append the event.
    """
    validate_points(points, design)
    _require_scorable(session, participant, design, trial)
    score = points_score(points, design)
    session.commit()
    participant = reread_for_writing(session, participant)
    _require_scorable(session, participant, design, trial)  # a submission may have moved on
    phase = participant.current_phase
    append_event(
        session,
        participant_id=participant.id,
        kind="score_check",
        phase=participant.current_phase,
        payload={
            "points": [list(point) for point in points],
            "score": score,
            **trial_payload(design, phase, participant.current_trial),
        },
        created_at=now,
    )
    mark_seen(session, participant, design, now)
    session.commit()
    return score


def noise_entropy(noise_seed: int, phase: int, session: int = 1, trial: int = 1) -> list[int]:
    """The seed of the noise stream of trial ``trial`` of ``phase``, made in ``session``.

    Trial 1 keeps the streams the paper's data were drawn from, bit for bit:
    ``[noise_seed, phase]`` in session 1 and ``[noise_seed, phase, session]`` in a return
    visit. A later trial of a phase draws from ``[noise_seed, phase, session, trial]``
    (session included even when 1, so that no trial k > 1 shares a seed with a trial 1).
    """
    if trial > 1:
        return [noise_seed, phase, session, trial]
    return [noise_seed, phase] if session == 1 else [noise_seed, phase, session]


def _require_scorable(
    session: Session, participant: Participant, design: StudyDesign, trial: int | None
) -> None:
    require_guided(participant, design)
    phase = participant.current_phase
    require_current_trial(participant, phase, resolve_trial(design, phase, trial))
    require_no_questionnaire_due(session, participant, design)
    require_session_open(session, participant, design)


def draw_noise(
    noise_seed: int,
    phase: int,
    skill: Skill,
    points: Points,
    sigma: float,
    session: int = 1,
    trial: int = 1,
) -> list[float] | list[list[float]]:
    """The eps_i of the teacher's actions in a trial: the participant's own stream
    (:func:`noise_entropy`).

    One number per point for the pendulum (as it has always been drawn); for a robot with
    several outputs one row per point, eps_i ~ N(0, sigma^2 I).
    """
    rng = np.random.default_rng(noise_entropy(noise_seed, phase, session, trial))
    if skill.robot == "pendulum":
        features = PendulumFeatures().transform(np.asarray(points, dtype=float))
        _, eps = teacher_actions(np.asarray(skill.theta_star), features, sigma, rng)
        return [float(value) for value in eps]
    features = skill.robot_model.features(np.asarray(points, dtype=float))
    _, eps = teacher_actions(skill.theta_star_matrix, features, sigma, rng)
    return [[float(value) for value in row] for row in eps]


def trial_payload(design: StudyDesign, phase: int, trial: int) -> dict[str, int]:
    """``{"trial": trial}`` for an event of a phase of several trials; nothing in a phase of
    one, whose events stay as they have always been logged."""
    return {"trial": trial} if design.trials_of(phase) > 1 else {}


@dataclass(frozen=True)
class SubmissionOutcome:
    next_phase: int | None
    next_trial: int | None
    completed: bool
    completion_code: str | None
    created: bool  # False for a repeat of a trial already submitted


def _outcome(
    submission: Submission, participant: Participant, design: StudyDesign, *, created: bool
) -> SubmissionOutcome:
    following = next_trial_after(submission.phase, submission.trial, design)
    # Questionnaires at the end stand between the last phase and completion.
    completed = following is None and not design.has_end_questionnaires
    return SubmissionOutcome(
        next_phase=None if following is None else following[0],
        next_trial=None if following is None else following[1],
        completed=completed,
        completion_code=participant.completion_code if completed else None,
        created=created,
    )


# Built once (constructing a statement costs more than running it on SQLite).
_SUBMISSION_OF_TRIAL = select(Submission).where(
    Submission.participant_id == bindparam("participant_id"),
    Submission.phase == bindparam("phase"),
    Submission.trial == bindparam("trial"),
)
_FIRST_SHOWN_AND_MOVED = select(
    func.min(case((Event.kind == "trial_shown", Event.created_at))),
    func.min(case((Event.kind == "slider_move", Event.created_at))),
).where(
    Event.participant_id == bindparam("participant_id"),
    Event.phase == bindparam("phase"),
    Event.kind.in_(("trial_shown", "slider_move")),
)


_SHOWN_AND_MOVED = select(Event.kind, Event.created_at, Event.payload).where(
    Event.participant_id == bindparam("participant_id"),
    Event.phase == bindparam("phase"),
    Event.kind.in_(("trial_shown", "slider_move")),
)


def _existing(
    session: Session, participant: Participant, phase: int, trial: int
) -> Submission | None:
    return session.scalar(
        _SUBMISSION_OF_TRIAL, {"participant_id": participant.id, "phase": phase, "trial": trial}
    )


def _first_shown_and_moved(
    session: Session, participant: Participant, design: StudyDesign, phase: int, trial: int
) -> tuple[datetime | None, datetime | None]:
    """When the trial was first displayed and a slider first moved in it, if ever.

    In a phase of one trial the database finds both; in a phase of several, the events'
    ``trial`` (put there by the server, :func:`trial_payload`) tells the trials apart.
    """
    parameters = {"participant_id": participant.id, "phase": phase}
    if design.trials_of(phase) == 1:
        shown_at, first_move_at = session.execute(_FIRST_SHOWN_AND_MOVED, parameters).one()
        return shown_at, first_move_at
    first: dict[str, datetime] = {}
    for kind, created_at, payload in session.execute(_SHOWN_AND_MOVED, parameters):
        if (payload or {}).get("trial") == trial and (
            kind not in first or created_at < first[kind]
        ):
            first[kind] = created_at
    return first.get("trial_shown"), first.get("slider_move")


def _seconds_since(start: datetime | None, end: datetime) -> float | None:
    return None if start is None else (end - start).total_seconds()


def _checked_demonstration(
    design: StudyDesign,
    phase: int,
    points: Points | None,
    actions: Sequence[Action] | None,
) -> tuple[Points, list[list[float]] | None]:
    """What trial ``phase`` asks for, checked: the via points of a states trial, or the given
    states and the participant's actions of an actions trial. A 422 says why for the other
    (points in an actions trial, actions in a states one)."""
    # A phase outside the study is checked as a states one: its check refuses it (409).
    phase_design = design.phase(phase) if 1 <= phase <= design.phases_total else None
    if phase_design is None or phase_design.demonstration == "states":
        if actions is not None and phase_design is not None:
            require_actions_trial(phase, phase_design)
        if points is None:
            raise InvalidInput(
                "points", f"phase {phase} asks for {design.points_per_trial} via points"
            )
        validate_points(points, design)
        return points, None
    if points is not None:
        raise InvalidInput(
            "points",
            f"phase {phase} asks for actions at its given states (demonstration = actions), "
            "not via points: send actions, one per given state",
        )
    if actions is None:
        count = len(phase_design.given_states or ())
        raise InvalidInput(
            "actions", f"phase {phase} asks for {count} actions, one per given state"
        )
    return given_states(phase_design, design), checked_actions(actions, phase_design, design)


def _evaluated(
    design: StudyDesign,
    participant: Participant,
    phase: int,
    trial: int,
    skill: Skill,
    states: Points,
    actions: list[list[float]] | None,
) -> dict[str, Any]:
    """The simulation of a submission (SPEC sections 4 and 7): the Submission's fields it
    computes. Runs outside any transaction."""
    domain = None if skill.robot == "pendulum" else design.via_domain
    visit = SessionPlan.of(design).session_of(phase)
    result: DemonstrationResult | ActionDemonstrationResult
    if actions is None:
        noise = draw_noise(participant.noise_seed, phase, skill, states, design.sigma, visit, trial)
        result = evaluate_demonstration(
            skill,
            np.asarray(states, dtype=float),
            np.asarray(noise),
            v_max=design.v_max,
            lam=RIDGE_LAMBDA,
            domain=domain,
        )
        fields: dict[str, Any] = {"demonstration": "states", "noise": noise, "score": result.score}
    else:
        bound = design.phase(phase).action_bound
        assert bound is not None  # an actions phase has one
        result = evaluate_actions(
            skill, states, actions, bound=bound, domain=design.via_domain, lam=RIDGE_LAMBDA
        )
        fields = {
            "demonstration": "actions",
            "noise": None,
            "score": None,
            "actions": result.actions,
            "action_bound": bound,
            "optimal_actions": result.optimal_actions,
            "action_error": result.action_error,
        }
    pendulum = skill.robot == "pendulum"
    return {
        **fields,
        "phi": result.phi,
        "phibar": result.phibar,
        "abs_det_phibar": result.abs_det_phibar,
        "theta": np.reshape(result.theta, (-1, len(result.phi))).tolist(),
        "theta_k": result.theta[0] if pendulum else None,
        "theta_d": result.theta[1] if pendulum else None,
        "e_rmse": result.e_rmse,
        "e_l2": result.e_l2,
        "diverged": result.diverged,
    }


def submit_demonstration(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    *,
    phase: int,
    trial: int | None = None,
    points: Points | None = None,
    actions: Sequence[Action] | None = None,
    now: datetime,
) -> SubmissionOutcome:
    """Store the one submission of trial ``trial`` of ``phase`` and advance; a repeat returns
    the first outcome. ``trial`` may be None where the phase has one trial.

    A states trial takes ``points``; an actions trial takes ``actions``, one row per given
    state (which, where the trial shows the optimal action, must be the confirmed ones).

    ``participant`` was read in a reading transaction (``begin_reading``, then
    ``authenticate``), which this ends before the simulation; the checks are repeated in
    the writing transaction that stores the result, so no lock is held while it runs.
    """
    states, taught = _checked_demonstration(design, phase, points, actions)
    trial = resolve_trial(design, phase, trial)
    existing = _existing(session, participant, phase, trial)
    if existing is not None:
        session.commit()
        mark_seen_after_reading(session, participant, design, now)
        return _outcome(existing, participant, design, created=False)
    require_current_trial(participant, phase, trial)
    require_no_questionnaire_due(session, participant, design)
    require_session_open(session, participant, design)
    if taught is not None:
        require_confirmed_actions(session, participant, design, phase, trial, taught)
    skill_name = current_phase_design(participant, design).skill
    feedback = list(feedback_now(participant, design))
    visit = SessionPlan.of(design).session_of(phase)
    session.commit()

    skill = design.skill(skill_name)
    computed = _evaluated(design, participant, phase, trial, skill, states, taught)

    # Fresh, and row-locked on PostgreSQL (SQLite's BEGIN IMMEDIATE already serialises
    # writers): another tab may have submitted this phase while the simulation ran. The
    # answer tells the participant the submission is saved: its commit is durable.
    begin_durable(session)
    participant = reread_for_writing(session, participant)
    existing = _existing(session, participant, phase, trial)
    if existing is not None:  # a concurrent copy of this request got there first
        mark_seen(session, participant, design, now)
        session.commit()
        return _outcome(existing, participant, design, created=False)
    require_current_trial(participant, phase, trial)
    require_no_questionnaire_due(session, participant, design)
    require_session_open(session, participant, design)
    shown_at, first_move_at = _first_shown_and_moved(session, participant, design, phase, trial)
    submission = Submission(
        participant_id=participant.id,
        phase=phase,
        trial=trial,
        session=visit,
        skill=skill_name,
        target={
            "theta_star": skill.theta_star_matrix.tolist(),
            "x0": list(skill.x0),
            "duration": skill.duration,
        },
        robot=skill.robot,
        guided="score" in feedback,
        feedback=feedback,
        points=[[float(value) for value in point] for point in states],
        sigma=design.sigma,
        v_max=design.v_max,
        domain={name: list(bounds) for name, bounds in design.via_domain.bounds().items()},
        lam=RIDGE_LAMBDA,
        shown_at=shown_at,
        first_move_at=first_move_at,
        submitted_at=now,
        seconds_from_display=_seconds_since(shown_at, now),
        seconds_from_first_move=_seconds_since(first_move_at, now),
        **computed,
    )
    session.add(submission)
    session.flush()
    # No score here: outside a guided trial it must appear in no log; nor the optimal
    # actions, which only a reveal shows.
    taught_payload = {"points": submission.points} if taught is None else {"actions": taught}
    append_event(
        session,
        participant_id=participant.id,
        kind="submission",
        phase=phase,
        payload={
            "submission_id": submission.id,
            **taught_payload,
            **trial_payload(design, phase, trial),
        },
        created_at=now,
    )
    phase_done = trial == design.trials_of(phase)
    advance(participant, design, now)
    # Questionnaires and return visits come between phases: after a phase's last trial.
    if phase_done and not design.questionnaires_after(phase):
        open_next_session(session, participant, design, phase, now)
    mark_seen(session, participant, design, now)
    if participant.completed_at is not None:
        append_event(
            session,
            participant_id=participant.id,
            kind="completed",
            phase=phase,
            payload=trial_payload(design, phase, trial) or None,
            created_at=now,
        )
    session.commit()
    return _outcome(submission, participant, design, created=True)
