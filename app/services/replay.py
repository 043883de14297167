"""The replay feedback (SPEC section 7): after a trial's submission, the learnt movement.

Where a phase gives ``replay`` to a participant's group, the participant sees, after each
submission of that phase, the movement the robot learnt from them (the rollout of the
submission's Theta~ from the skill's start) over the target movement, and then goes on.
Until they do, the replay of that trial is their step (``GET /api/participants/me`` says
so, and a reload shows it again); going on is recorded on the submission with the seconds
from the submission to then. A submission of the next trial ends the replay too (an API
client need not watch it), and its time then stays null.

The learnt movement is given only after that trial's submission and only where the study
gives that participant the replay in that trial: the server refuses it (409) everywhere
else, whatever a page asks. With it comes what the phase's ``replay_measure`` says of it:
nothing, the submission's E_RMSE, or a verdict for a summary in words (:func:`verdict`).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache

import numpy as np
from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from app.design import StudyDesign
from app.models import Participant, Submission
from app.phase_design import ReplayMeasure
from app.services.errors import Conflict, NotFound
from app.services.events import append_event
from app.services.protocol import mark_seen
from app.teaching import Rollout, Skill, target_rollout

REPLAY = "replay"
#: The summary's verdicts, by E_RMSE as a fraction of the baseline (:func:`baseline_rmse`,
#: the E_RMSE of a robot that stays at the start): "close" up to the first, "partly" up to
#: the second (no better than staying put), "far" beyond.
CLOSE_FRACTION = 1 / 3
PARTLY_FRACTION = 1.0

# A learnt rollout at the robot's step (30 001 states of the pendulum, 10 001 of the arm:
# some hundreds of kB) is kept for the few submissions being replayed at any moment, so
# that another frame rate, a reload or the Replay button does not integrate it again.
LEARNT_ROLLOUTS_KEPT = 16


@dataclass(frozen=True)
class PendingReplay:
    """The trial whose replay the participant is to watch before going on."""

    phase: int
    trial: int
    skill: str


@dataclass(frozen=True)
class LearntMovement:
    """What the replay shows: the learnt and the target rollout of one submission."""

    phase: int
    trial: int
    skill: Skill
    learnt: Rollout
    diverged: bool
    measure: ReplayMeasure = "none"
    e_rmse: float | None = None  # given only where the measure is "e_rmse"
    verdict: str | None = None  # given only where the measure is "summary"


@dataclass(frozen=True)
class ReplayContinued:
    phase: int
    trial: int
    continued_at: datetime
    feedback_seconds: float
    created: bool  # False for a repeat


def study_has_replay(design: StudyDesign) -> bool:
    """Whether any group gets the replay in any phase (the paper's study: none)."""
    return any(REPLAY in kinds for phase in design.phases for kinds in phase.feedback.values())


def replay_given(design: StudyDesign, group: str, phase: int) -> bool:
    return REPLAY in design.feedback(phase, group)


_LATEST_SUBMISSION = (
    select(Submission)
    .where(Submission.participant_id == bindparam("participant_id"))
    .order_by(Submission.submitted_at.desc(), Submission.id.desc())
    .limit(1)
)
_SUBMISSION_OF_TRIAL = select(Submission).where(
    Submission.participant_id == bindparam("participant_id"),
    Submission.phase == bindparam("phase"),
    Submission.trial == bindparam("trial"),
)


def pending_replay(
    session: Session, participant: Participant, design: StudyDesign
) -> PendingReplay | None:
    """The replay the participant has still to watch: that of their latest submission, when
    its trial gives them the replay and they have not gone on from it. A study without the
    replay asks the database nothing."""
    if not study_has_replay(design):
        return None
    latest = session.scalar(_LATEST_SUBMISSION, {"participant_id": participant.id})
    if (
        latest is None
        or latest.feedback_continued_at is not None
        or not replay_given(design, participant.group, latest.phase)
    ):
        return None
    return PendingReplay(phase=latest.phase, trial=latest.trial, skill=latest.skill)


def _require_trial(design: StudyDesign, phase: int, trial: int) -> None:
    """NotFound (404) for a phase or trial the study does not have."""
    if not 1 <= phase <= design.phases_total:
        raise NotFound(f"the study has no phase {phase}; its phases are 1..{design.phases_total}")
    trials = design.trials_of(phase)
    if not 1 <= trial <= trials:
        raise NotFound(f"phase {phase} has no trial {trial}; its trials are 1..{trials}")


def _replayed_submission(
    session: Session, participant: Participant, design: StudyDesign, phase: int, trial: int
) -> Submission:
    """The participant's submission of that trial, where the replay is theirs to see."""
    _require_trial(design, phase, trial)
    if not replay_given(design, participant.group, phase):
        raise Conflict(f"there is no replay in trial {trial} of phase {phase} for your group")
    submission = session.scalar(
        _SUBMISSION_OF_TRIAL, {"participant_id": participant.id, "phase": phase, "trial": trial}
    )
    if submission is None:
        raise Conflict(
            f"trial {trial} of phase {phase} is not submitted yet: its replay comes after it"
        )
    return submission


@lru_cache(maxsize=LEARNT_ROLLOUTS_KEPT)
def learnt_rollout(skill: Skill, theta_rows: tuple[tuple[float, ...], ...]) -> Rollout:
    """The rollout of the learnt controller Theta~ (rows) from ``skill``'s start, for its
    duration, on the robot's own step (as E_RMSE compares it); read-only, as it is shared."""
    rollout = skill.robot_model.simulate(np.asarray(theta_rows), skill.x0, skill.duration)
    for array in (rollout.times, rollout.states, rollout.robot_states):
        if array is not None:
            array.flags.writeable = False
    return rollout


@lru_cache(maxsize=64)
def baseline_rmse(skill: Skill) -> float:
    """The E_RMSE (eq. rmse, mean over s = 1..S of ||x_s - x^_s||) of a learnt robot that
    stays at the start: how far the target moves from it, on average."""
    states = target_rollout(skill).states
    return float(np.linalg.norm(states[1:] - states[0], axis=1).mean())


def verdict(e_rmse: float, baseline: float, diverged: bool) -> str:
    """The summary's word for a learnt movement: "close", "partly" or "far" (a diverged one,
    or a target that does not move at all and is missed, is far)."""
    if diverged or not np.isfinite(e_rmse):
        return "far"
    if baseline <= 0.0:
        return "close" if e_rmse <= 0.0 else "far"
    ratio = e_rmse / baseline
    if ratio <= CLOSE_FRACTION:
        return "close"
    return "partly" if ratio < PARTLY_FRACTION else "far"


def learnt_movement(
    session: Session, participant: Participant, design: StudyDesign, phase: int, trial: int
) -> LearntMovement:
    """The learnt movement of the participant's submission of trial ``trial`` of ``phase``.

    NotFound for a phase or trial the study does not have; Conflict where the study gives
    this participant no replay in that trial, or before its submission.
    """
    submission = _replayed_submission(session, participant, design, phase, trial)
    skill = design.skill(submission.skill)
    theta = tuple(tuple(float(value) for value in row) for row in submission.theta)
    measure = design.phase(phase).replay_measure
    return LearntMovement(
        phase=phase,
        trial=trial,
        skill=skill,
        learnt=learnt_rollout(skill, theta),
        diverged=submission.diverged,
        measure=measure,
        e_rmse=submission.e_rmse if measure == "e_rmse" else None,
        verdict=(
            verdict(submission.e_rmse, baseline_rmse(skill), submission.diverged)
            if measure == "summary"
            else None
        ),
    )


def continue_after_replay(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    phase: int,
    trial: int,
    now: datetime,
) -> ReplayContinued:
    """Record that the participant went on from the replay of that trial, and when; a
    repeat answers the first record and changes nothing.

    Conflict where the study gives no replay there, before the submission, or once the
    replay is no longer the participant's step (they submitted a later trial meanwhile).
    ``participant`` was read in this writing transaction (``authenticate``).
    """
    submission = _replayed_submission(session, participant, design, phase, trial)
    if submission.feedback_continued_at is not None:
        session.commit()
        return _continued(submission, created=False)
    pending = pending_replay(session, participant, design)
    if pending is None or (pending.phase, pending.trial) != (phase, trial):
        raise Conflict(
            f"the replay of trial {trial} of phase {phase} is over: a later trial was submitted"
        )
    submission.feedback_continued_at = now
    submission.feedback_seconds = (now - submission.submitted_at).total_seconds()
    append_event(
        session,
        participant_id=participant.id,
        kind="replay_continued",
        phase=phase,
        payload={"trial": trial, "feedback_seconds": submission.feedback_seconds},
        created_at=now,
    )
    mark_seen(session, participant, design, now)
    session.commit()
    return _continued(submission, created=True)


def _continued(submission: Submission, *, created: bool) -> ReplayContinued:
    """The record of going on, from a submission whose replay was continued."""
    continued_at, seconds = submission.feedback_continued_at, submission.feedback_seconds
    if continued_at is None or seconds is None:
        raise ValueError(f"submission {submission.id} has no record of going on from its replay")
    return ReplayContinued(
        phase=submission.phase,
        trial=submission.trial,
        continued_at=continued_at,
        feedback_seconds=seconds,
        created=created,
    )
