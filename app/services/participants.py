"""Participants: enrolment, token authentication, the saved sliders and client events.

A participant is known by a random token (``secrets.token_urlsafe(32)``, 256 bits) that
only their browser holds; the database keeps its SHA-256, so a copy of the database lets
nobody act as a participant. The token, not the recruiter's id, resumes a session.
"""

from __future__ import annotations

import hashlib
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from functools import cache
from typing import Any, cast

from sqlalchemy import Insert, Table, bindparam, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.design import StudyDesign
from app.models import Draft, Participant, RetiredToken
from app.services.actions import Action, checked_draft_actions, require_actions_trial
from app.services.errors import Conflict, InvalidInput, NotAuthenticated
from app.services.events import append_event, canonical_json
from app.services.protocol import (
    mark_seen,
    require_current_trial,
    reread_for_writing,
    resolve_trial,
    take_slot,
)
from app.services.sessions import participant_by_return_key, require_session_open
from app.services.trials import Points, trial_payload, validate_points

TOKEN_BYTES = 32
NOISE_SEED_BITS = 63  # fits a signed 64-bit column on every backend
# How long a consent request may be repeated with its enrolment key (a browser's retries).
ENROLMENT_REPEAT_WINDOW = timedelta(minutes=10)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def _held_by_a_participant(session: Session, held_token: str) -> Conflict | None:
    """The refusal of a consent from a browser that holds ``held_token``: a participant's
    token, or one a return link in another browser replaced (None for neither)."""
    token_hash = hash_token(held_token)
    if session.scalar(select(Participant.id).where(Participant.token_hash == token_hash)):
        return Conflict(
            "this browser already takes part in the study; it cannot start it again "
            "(GET /api/participants/me says where it is)"
        )
    if retired_token_holder(session, held_token) is not None:
        return Conflict(
            "this browser's participant continues the study in another browser, where their "
            "return link signed them in; they cannot start it again (open the return link "
            "here to continue in this browser)"
        )
    return None


def retired_token_holder(session: Session, token: str) -> Participant | None:
    """The participant whose ``token`` a newer one replaced (a return link opened in another
    browser, or a repeated consent), if any: the browser that holds it is theirs, but no
    longer signed in."""
    return session.scalar(
        select(Participant)
        .join(RetiredToken, RetiredToken.participant_id == Participant.id)
        .where(RetiredToken.token_hash == hash_token(token))
    )


@dataclass(frozen=True)
class AlreadyInStudy:
    """A visitor of the study link who is in the study already."""

    participant: Participant
    # True: their browser's token was replaced (a return link opened elsewhere), so the
    # study goes on in another browser; False: their recruiter id has started.
    elsewhere: bool

    @property
    def finished(self) -> bool:
        """Their part is over: completed, or closed by a late return (both give a code)."""
        return self.participant.completion_code is not None


def already_in_study(
    session: Session, token: str | None, external_id: str | None
) -> AlreadyInStudy | None:
    """Whether the browser holding ``token`` (not a valid one: that browser is sent on to
    where it is), or the recruiter id ``external_id``, is someone in the study already."""
    if token and (holder := retired_token_holder(session, token)) is not None:
        return AlreadyInStudy(holder, elsewhere=True)
    if external_id:
        started = session.scalar(select(Participant).where(Participant.external_id == external_id))
        if started is not None:
            return AlreadyInStudy(started, elsewhere=False)
    return None


def _external_id_taken(external_id: str) -> Conflict:
    return Conflict(
        f"participant id {external_id!r} has already started this study; it cannot start "
        "again (return to the browser you started in to continue)"
    )


@dataclass(frozen=True)
class Enrolment:
    participant: Participant
    token: str
    created: bool  # False for a repeat of a consent request whose answer was lost


def create_participant(
    session: Session,
    design: StudyDesign,
    *,
    assignment_seed: int,
    external_id: str | None,
    enrolment_key: str | None = None,
    held_token: str | None = None,
    recruiter_params: dict[str, str],
    now: datetime,
) -> Enrolment:
    """Enrol a consenting participant, assign their group, commit.

    With ``enrolment_key``, a repeat of the same request within
    :data:`ENROLMENT_REPEAT_WINDOW` (the browser retrying after its answer was lost) gives
    the participant it made a new token instead of making a second participant, or, with
    a recruiter id, refusing them as already started. A recruiter id the study does not
    take (:meth:`StudyDesign.external_id_problem`) is refused before anything is stored.
    A browser that holds a participant's token (``held_token``, its cookie), or one a
    return link in another browser replaced, is someone in the study already: refused
    (409), so that the same person is not enrolled twice.
    """
    if problem := design.external_id_problem(external_id):
        raise InvalidInput("external_id", problem)
    if enrolment_key is not None and (
        repeat := _repeated_enrolment(session, enrolment_key, external_id, now)
    ):
        return repeat
    if held_token and (refusal := _held_by_a_participant(session, held_token)):
        raise refusal
    if external_id is not None and session.scalar(
        select(Participant.id).where(Participant.external_id == external_id)
    ):
        # On PostgreSQL each statement reads what is committed when it starts: a copy of
        # this request may have committed between the look for a repeat and this one.
        if enrolment_key is not None and (
            repeat := _repeated_enrolment(session, enrolment_key, external_id, now)
        ):
            return repeat
        raise _external_id_taken(external_id)
    token = secrets.token_urlsafe(TOKEN_BYTES)
    slot = take_slot(session, design, assignment_seed, now)
    participant = Participant(
        token_hash=hash_token(token),
        external_id=external_id,
        enrolment_key_hash=None if enrolment_key is None else hash_token(enrolment_key),
        recruiter_params=recruiter_params,
        group=slot.group,
        assigned_at=now,
        noise_seed=secrets.randbits(NOISE_SEED_BITS),
        current_phase=1,
        created_at=now,
        consented_at=now,
        last_seen_at=now,
    )
    session.add(participant)
    try:
        session.flush()
    except IntegrityError:
        # A concurrent copy of this request, or another with the same recruiter id, got
        # past the checks above first (PostgreSQL; SQLite runs one writer at a time).
        session.rollback()
        if enrolment_key is not None and (
            repeat := _repeated_enrolment(session, enrolment_key, external_id, now)
        ):
            return repeat
        raise _external_id_taken(external_id or "") from None
    slot.participant_id = participant.id
    append_event(
        session,
        participant_id=participant.id,
        kind="consent",
        phase=None,
        payload={"slot": slot.slot, "block": slot.block},
        created_at=now,
    )
    session.commit()
    return Enrolment(participant, token, created=True)


def _repeated_enrolment(
    session: Session, enrolment_key: str, external_id: str | None, now: datetime
) -> Enrolment | None:
    """The participant an earlier request with ``enrolment_key`` made, with a new token.

    The old token is no longer valid: its answer never arrived (or, if it did, the same
    browser now holds the new one).
    """
    participant = session.scalar(
        select(Participant).where(Participant.enrolment_key_hash == hash_token(enrolment_key))
    )
    if participant is None:
        return None
    if participant.external_id != external_id:
        raise Conflict("this enrolment key was made for another consent; make a new one")
    if now - participant.consented_at > ENROLMENT_REPEAT_WINDOW:
        raise Conflict(
            "this consent was given more than "
            f"{ENROLMENT_REPEAT_WINDOW.total_seconds() / 60:g} minutes ago and cannot be "
            "repeated; return to the browser you started in to continue"
        )
    return _renew_token(session, participant, "consent_repeated", now)


def return_with_key(session: Session, design: StudyDesign, key: str, now: datetime) -> Enrolment:
    """Sign a participant back in from their return link (or, for a recruiter's
    participant, their recruiter id), with a new token; commits.

    A return visit may come from another browser, days later, without the cookie: the
    link's key stands for the token, which is renewed (the old one stops working).
    """
    participant = participant_by_return_key(session, design, key)
    return _renew_token(session, participant, "return_link", now)


def _renew_token(session: Session, participant: Participant, kind: str, now: datetime) -> Enrolment:
    """A new token for ``participant`` (the old one stops working), logged as ``kind``;
    commits."""
    token = secrets.token_urlsafe(TOKEN_BYTES)
    # The browser holding the old one is still this participant's (a return link opened
    # elsewhere): its pages can say so, and it cannot enrol them again.
    retired = RetiredToken(
        token_hash=participant.token_hash, participant_id=participant.id, retired_at=now
    )
    session.add(retired)
    participant.token_hash = hash_token(token)
    append_event(
        session, participant_id=participant.id, kind=kind, phase=None, payload=None, created_at=now
    )
    session.commit()
    return Enrolment(participant, token, created=False)


_BY_TOKEN_HASH = select(Participant).where(Participant.token_hash == bindparam("token_hash"))


def require_token(token: str | None) -> str:
    """``token`` if the request carries one, else the 401 that says how to send it."""
    if not token:
        raise NotAuthenticated(
            "not signed in: send the participant token as the teachlab_participant cookie "
            "or an 'Authorization: Bearer' header"
        )
    return token


def authenticate(session: Session, token: str | None) -> Participant:
    """The participant holding ``token``, read in the session's current transaction.

    Called inside a writing transaction, the participant's phase a route acts on cannot
    change under it. The busiest writes (events, saved sliders, score checks, the
    submission) begin a reading transaction first (:func:`app.db.begin_reading`), so that
    the look-up and their checks hold no write lock; their service ends it and, where the
    phase matters, reads the participant again in its writing transaction
    (:func:`~app.services.protocol.reread_for_writing`). A route that only reads begins a
    reading transaction too.
    """
    participant = session.scalar(_BY_TOKEN_HASH, {"token_hash": hash_token(require_token(token))})
    if participant is None:
        raise NotAuthenticated("the participant token is not valid")
    return participant


def save_draft(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    *,
    phase: int,
    trial: int | None = None,
    points: Points | None = None,
    actions: Sequence[Action | None] | None = None,
    now: datetime,
) -> None:
    """Keep the sliders' values of the current trial so that a reload restores them: the
    via points of a states trial, the actions set so far in an actions trial (at most one
    per given state, None where none is set yet).

    ``trial`` may be None where the phase has one trial; a draft of another trial is a 409.
    ``participant`` was read in a reading transaction (``begin_reading``, then
    ``authenticate``), in which the sliders are checked; this ends it, and the writing
    transaction holds the write lock only to check the trial again and store them.
    """
    phase_design = design.phase(phase) if 1 <= phase <= design.phases_total else None
    draft_actions: list[list[float] | None] | None = None
    if phase_design is not None and phase_design.demonstration == "actions":
        if points is not None:
            raise InvalidInput(
                "points", f"phase {phase} asks for actions at its given states, not via points"
            )
        draft_actions = checked_draft_actions(actions or [], phase_design, design)
        values: list[list[float]] = []
    else:
        if actions is not None and phase_design is not None:
            require_actions_trial(phase, phase_design)
        if points is None:
            raise InvalidInput("points", f"phase {phase} asks for via points")
        validate_points(points, design)
        values = [[float(value) for value in point] for point in points]
    trial = resolve_trial(design, phase, trial)
    require_current_trial(participant, phase, trial)
    require_session_open(session, participant, design)
    session.commit()
    participant = reread_for_writing(session, participant)
    require_current_trial(participant, phase, trial)  # a submission may have moved them on
    require_session_open(session, participant, design)
    row = {
        "participant_id": participant.id,
        "phase": phase,
        "trial": trial,
        "points": values,
        "actions": draft_actions,
        "updated_at": now,
    }
    session.connection().execute(_draft_upsert(session.get_bind().dialect.name), row)
    mark_seen(session, participant, design, now)
    session.commit()


# A declarative class's table is typed as any FromClause; Draft's is the Table it declares.
_DRAFTS = cast(Table, Draft.__table__)


@cache
def _draft_upsert(dialect: str) -> Insert:
    """The statement that stores a participant's one draft row, new or replacing theirs.

    One INSERT ... ON CONFLICT DO UPDATE (SQLite and PostgreSQL say it alike) instead of
    loading the row and flushing an ORM update: the sliders are saved every pause of the
    page, and the two round trips through the ORM were most of such a request's work.
    Built once per dialect.
    """
    insert = postgresql.insert if dialect == "postgresql" else sqlite.insert
    statement = insert(_DRAFTS)
    replaced = {
        column.name: statement.excluded[column.name]
        for column in _DRAFTS.columns
        if not column.primary_key
    }
    return statement.on_conflict_do_update(index_elements=[_DRAFTS.c.participant_id], set_=replaced)


@dataclass(frozen=True)
class SavedSliders:
    """What the participant's current trial has saved: the via points of a states trial
    (coordinates in the robot's order) or the actions set so far in an actions trial (rows
    of the robot's outputs, None where an action is not set yet); the other is None."""

    points: list[tuple[float, ...]] | None
    actions: list[list[float] | None] | None


NO_SAVED_SLIDERS = SavedSliders(points=None, actions=None)


def current_sliders(session: Session, participant: Participant) -> SavedSliders:
    """The saved sliders of the participant's current trial (nothing saved: both None).

    One look-up of the draft row gives both: the session forgets a row nothing refers to,
    so asking for the points and the actions separately would read it twice.
    """
    draft = session.get(Draft, participant.id)
    if draft is None or (draft.phase, draft.trial) != (
        participant.current_phase,
        participant.current_trial,
    ):
        return NO_SAVED_SLIDERS
    if draft.actions is not None:
        return SavedSliders(points=None, actions=draft.actions)
    points = [tuple(float(value) for value in point) for point in draft.points]
    return SavedSliders(points=points, actions=None)


def record_client_event(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    *,
    kind: str,
    phase: int | None,
    detail: dict[str, Any] | None,
    max_detail_bytes: int,
    now: datetime,
) -> None:
    """Log what the participant's browser reports (page views, focus, trial display...).

    ``detail`` is bounded (``max_detail_bytes`` of compact JSON): the study's pages send a
    few dozen bytes, and a client that sends more would fill the log, not inform it. An
    event of the participant's current phase, where it has several trials, gets the
    current ``trial`` in its payload from the server (what the page says of it is replaced),
    so that a trial's display and first move are its own.
    ``participant`` was read in a reading transaction (``begin_reading``, then
    ``authenticate``), which this ends: the event's own transaction holds the write lock
    only to append it. In a study with a phase of several trials the participant is read
    again in it, since the trial goes into the payload and a submission may have moved
    them on meanwhile.
    """
    if phase is not None and phase > design.phases_total:
        raise InvalidInput("phase", f"must be in 1..{design.phases_total}, got {phase}")
    if detail is not None:
        size = len(canonical_json(detail).encode())
        if size > max_detail_bytes:
            raise InvalidInput(
                "detail",
                f"is {size} bytes as JSON; an event's detail may hold at most "
                f"{max_detail_bytes} bytes",
            )
    session.commit()
    if design.has_multi_trial_phase:
        participant = reread_for_writing(session, participant)
    trial = (
        {}
        if phase != participant.current_phase
        else trial_payload(design, phase, participant.current_trial)
    )
    if trial:
        detail = {**(detail or {}), **trial}
    append_event(
        session,
        participant_id=participant.id,
        kind=kind,
        phase=phase,
        payload=detail,
        created_at=now,
    )
    mark_seen(session, participant, design, now)
    session.commit()
