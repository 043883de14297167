"""The study protocol: permuted-block group assignment and the phase state machine.

Assignment. Slot n of the sequence lies in block b = n // block_size; block b holds every
group block_size / len(groups) times in the order of a permutation drawn by
``numpy.random.default_rng([assignment_seed, b])``, so the sequence is reproducible from
the seed alone. A participant who has been silent for longer than the design's inactivity
timeout without completing gives their slot back; the next arrival takes the lowest free
slot before a new one is opened, so every block fills up with people who finish and the
groups stay balanced among finishers. A dropout who comes back takes a free slot of their
own group again when there is one. Releasing and taking a slot happen in one
transaction that holds the write lock (SQLite: BEGIN IMMEDIATE; PostgreSQL: an advisory
lock), so simultaneous arrivals, in one process or many, never share a slot.

State machine. A participant is in exactly one trial of one phase at a time: phase
1..phases_total, trial 1..trials of that phase. Submitting trial k of n moves to trial
k + 1, and submitting the last trial to trial 1 of the next phase; after the last trial of
the last phase the participant is completed and can do nothing more.
"""

from __future__ import annotations

import secrets
from datetime import datetime, timedelta

import numpy as np
from sqlalchemy import bindparam, func, select
from sqlalchemy.orm import Session

from app.db import lock_for_update
from app.design import PhaseDesign, StudyDesign
from app.models import AssignmentSlot, Participant, ReturnVisit
from app.phase_design import FeedbackKind
from app.services.errors import Conflict, InvalidInput
from app.services.events import append_event

# last_seen_at is renewed at most this often (see last_seen_resolution).
LAST_SEEN_RESOLUTION = timedelta(seconds=30)
# Advisory lock key (PostgreSQL) for the assignment sequence.
ASSIGNMENT_LOCK = 0x7465_6163_6802
COMPLETION_CODE_ALPHABET = "ABCDEFGHJKLMNPQRSTUVWXYZ23456789"
COMPLETION_CODE_LENGTH = 10


def block_groups(groups: tuple[str, ...], block_size: int, seed: int, block: int) -> list[str]:
    """The groups of permuted block ``block``, in order of arrival.

    Each of the g groups appears block_size / g times; the order is
    ``default_rng([seed, block]).permutation`` of the groups repeated.
    """
    if block_size % len(groups):
        raise ValueError(f"block_size {block_size} is not a multiple of {len(groups)} groups")
    repeated = np.repeat(np.array(groups, dtype=object), block_size // len(groups))
    return [str(group) for group in np.random.default_rng([seed, block]).permutation(repeated)]


def inactivity_cutoff(design: StudyDesign, now: datetime) -> datetime:
    """A participant last seen before this time is inactive."""
    return now - timedelta(minutes=design.inactivity_timeout_minutes)


def release_inactive_slots(session: Session, design: StudyDesign, now: datetime) -> list[int]:
    """Free the slots of participants silent for longer than the timeout; their ids."""
    cutoff = inactivity_cutoff(design, now)
    query = (
        select(AssignmentSlot, Participant.id)
        .join(Participant, AssignmentSlot.participant_id == Participant.id)
        .where(Participant.completed_at.is_(None), Participant.last_seen_at < cutoff)
    )
    # Away between sessions is not gone: who finished a session keeps their place until
    # they begin the next (then stopping inside it is dropping out), and so does one the
    # study closed. The dashboard's "dropped out" is this rule (app.services.dashboard).
    if design.sessions:
        between_or_closed = select(ReturnVisit.participant_id).where(
            ReturnVisit.returned_at.is_(None) | ReturnVisit.closed_at.is_not(None)
        )
        query = query.where(Participant.id.not_in(between_or_closed))
    stale = session.execute(query).all()
    for slot, _ in stale:
        slot.participant_id = None
        slot.released_at = now
    session.flush()
    return [participant_id for _, participant_id in stale]


def take_slot(session: Session, design: StudyDesign, seed: int, now: datetime) -> AssignmentSlot:
    """The slot (and so the group) of the next arrival, locked for this transaction.

    The caller sets ``participant_id`` once the participant row exists.
    """
    lock_for_update(session, ASSIGNMENT_LOCK)
    released = release_inactive_slots(session, design, now)
    for participant_id in released:
        append_event(
            session,
            participant_id=participant_id,
            kind="slot_released",
            phase=None,
            payload={"inactive_minutes": design.inactivity_timeout_minutes},
            created_at=now,
        )
    slot = session.scalars(
        select(AssignmentSlot)
        .where(AssignmentSlot.participant_id.is_(None))
        .order_by(AssignmentSlot.slot)
        .limit(1)
    ).first()
    if slot is None:
        number = session.scalar(select(func.count()).select_from(AssignmentSlot)) or 0
        block, position = divmod(number, design.block_size)
        group = block_groups(design.groups, design.block_size, seed, block)[position]
        slot = AssignmentSlot(slot=number, block=block, group=group, assigned_at=now)
        session.add(slot)
    slot.assigned_at = now
    slot.released_at = None
    session.flush()
    return slot


def was_inactive(participant: Participant, design: StudyDesign, now: datetime) -> bool:
    """Whether the participant's previous request is older than the inactivity timeout."""
    return participant.last_seen_at < inactivity_cutoff(design, now)


def reclaim_slot(
    session: Session, participant: Participant, design: StudyDesign, now: datetime
) -> AssignmentSlot | None:
    """Give a returning dropout a free slot of their own group back, if there is one.

    Their group is fixed, so holding such a slot again makes them count in the balance
    once more, and the next arrival opens or takes another slot instead of this one.
    """
    if participant.completed_at is not None or participant.is_preview:
        return None  # a preview never holds a place in the balance
    lock_for_update(session, ASSIGNMENT_LOCK)
    holds = select(AssignmentSlot.slot).where(AssignmentSlot.participant_id == participant.id)
    if session.scalar(holds) is not None:
        return None
    slot = session.scalars(
        select(AssignmentSlot)
        .where(AssignmentSlot.participant_id.is_(None), AssignmentSlot.group == participant.group)
        .order_by(AssignmentSlot.slot)
        .limit(1)
    ).first()
    if slot is None:
        return None
    slot.participant_id, slot.assigned_at, slot.released_at = participant.id, now, None
    append_event(
        session,
        participant_id=participant.id,
        kind="slot_reclaimed",
        phase=None,
        payload={"slot": slot.slot, "block": slot.block},
        created_at=now,
    )
    return slot


def last_seen_resolution(design: StudyDesign) -> timedelta:
    """How old ``last_seen_at`` may grow before a request of the participant renews it.

    Renewing it on every request would make every read a write, queued on the database's
    one write lock. A sixtieth of the inactivity timeout (30 s at most) keeps the
    dropout rule and the dashboard's "active" exact to well within the timeout.
    """
    return min(LAST_SEEN_RESOLUTION, timedelta(minutes=design.inactivity_timeout_minutes) / 60)


def mark_seen(
    session: Session, participant: Participant, design: StudyDesign, now: datetime
) -> bool:
    """Note the participant's request in ``last_seen_at`` when it is stale; the caller
    commits. Whether anything changed.

    A participant back after longer than the inactivity timeout may have lost their place
    in the group balance; they take a free one of their group back (:func:`reclaim_slot`).
    """
    if now - participant.last_seen_at < last_seen_resolution(design):
        return False
    if was_inactive(participant, design, now):
        reclaim_slot(session, participant, design, now)
    participant.last_seen_at = now
    return True


def mark_seen_after_reading(
    session: Session, participant: Participant, design: StudyDesign, now: datetime
) -> None:
    """:func:`mark_seen` for a request that only read: its reading transaction has ended,
    and this writes, in a short transaction of its own, only when there is a change."""
    if mark_seen(session, participant, design, now):
        session.commit()


# Reloads the participant's row into the identity map (their phase may have moved on).
_PARTICIPANT_FOR_UPDATE = (
    select(Participant)
    .where(Participant.id == bindparam("participant_id"))
    .with_for_update()
    .execution_options(populate_existing=True)
)


def reread_for_writing(session: Session, participant: Participant) -> Participant:
    """``participant`` read afresh and locked, for the writing transaction it begins.

    A write checks what it needs in a reading transaction first (no lock held while it
    validates and computes), then begins its writing transaction with this: on SQLite the
    statement takes the write lock (BEGIN IMMEDIATE), on PostgreSQL it locks the row, and
    either way the caller checks the participant's phase again, as another tab may have
    moved it on meanwhile.
    """
    return session.scalars(_PARTICIPANT_FOR_UPDATE, {"participant_id": participant.id}).one()


def current_phase_design(participant: Participant, design: StudyDesign) -> PhaseDesign:
    return design.phase(participant.current_phase)


def is_guided_now(participant: Participant, design: StudyDesign) -> bool:
    """Whether the participant may ask for the score in the trial they are in."""
    return "score" in feedback_now(participant, design)


def feedback_now(participant: Participant, design: StudyDesign) -> tuple[FeedbackKind, ...]:
    """The feedback kinds the participant gets in the trial they are in (none once done)."""
    if participant.completed_at is not None:
        return ()
    return design.feedback(participant.current_phase, participant.group)


def require_active(participant: Participant) -> None:
    if participant.completed_at is not None:
        raise Conflict("you have already completed the study")


def require_current_phase(participant: Participant, phase: int) -> None:
    """Refuse to act in any phase but the participant's current one."""
    require_active(participant)
    if phase != participant.current_phase:
        raise Conflict(
            f"phase {phase} is not your current phase; you are in phase {participant.current_phase}"
        )


def require_current_trial(participant: Participant, phase: int, trial: int) -> None:
    """Refuse to act in any trial but the participant's current one (409)."""
    require_current_phase(participant, phase)
    if trial != participant.current_trial:
        raise Conflict(
            f"trial {trial} of phase {phase} is not your current trial; you are in trial "
            f"{participant.current_trial}"
        )


def resolve_trial(design: StudyDesign, phase: int, trial: int | None) -> int:
    """The trial a request names: ``trial``, which may be left out (meaning 1) only where
    the phase has one trial. InvalidInput (422) when it is missing or not of the phase."""
    if not 1 <= phase <= design.phases_total:
        return 1 if trial is None else trial  # the phase itself is refused by its check
    trials = design.trials_of(phase)
    if trial is None:
        if trials > 1:
            raise InvalidInput(
                "trial", f"is required: phase {phase} has {trials} trials (1..{trials})"
            )
        return 1
    if not 1 <= trial <= trials:
        raise InvalidInput(
            "trial",
            f"must be in 1..{trials}: phase {phase} has {trials} trial"
            f"{'s' if trials != 1 else ''}, got {trial}",
        )
    return trial


def require_guided(participant: Participant, design: StudyDesign) -> None:
    require_active(participant)
    if not is_guided_now(participant, design):
        raise Conflict(
            f"the score is not available in phase {participant.current_phase}: "
            "this trial is not guided"
        )


def next_phase_after(phase: int, design: StudyDesign) -> int | None:
    return phase + 1 if phase < design.phases_total else None


def next_trial_after(phase: int, trial: int, design: StudyDesign) -> tuple[int, int] | None:
    """The (phase, trial) after trial ``trial`` of ``phase``; None after the study's last."""
    if trial < design.trials_of(phase):
        return phase, trial + 1
    following = next_phase_after(phase, design)
    return None if following is None else (following, 1)


def new_completion_code() -> str:
    """A random code to paste into the recruiter's site (no look-alike characters)."""
    return "".join(secrets.choice(COMPLETION_CODE_ALPHABET) for _ in range(COMPLETION_CODE_LENGTH))


def advance(participant: Participant, design: StudyDesign, now: datetime) -> None:
    """Move past the current trial: to the phase's next trial, else to trial 1 of the next
    phase; after the last trial of the last phase the participant is completed.

    A study with questionnaires at the end keeps the participant on the last trial: the
    last of those questionnaires completes the study (app.services.questionnaires).
    """
    following = next_trial_after(participant.current_phase, participant.current_trial, design)
    if following is None:
        if design.has_end_questionnaires:
            return
        participant.completed_at = now
        participant.completion_code = new_completion_code()
    else:
        participant.current_phase, participant.current_trial = following
