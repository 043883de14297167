"""Return visits: the break after a session, the return, late returns and return links.

When a participant ends a session that another follows (its last phase submitted and the
questionnaires there answered), a :class:`~app.models.ReturnVisit` row is made: the next
session opens ``after_days`` later and closes ``window_days`` after that (UTC), and the
row holds the key of the participant's return link. Until it opens the participant
waits; trials of the next session are refused (409). The first request for their state
once it has opened starts the session (``returned_at``); after ``closes_at`` the return
is recorded as late and the study's rule applies: ``allowed`` goes on, ``closed`` ends
the participant's part with the ``closed`` outcome (and a completion code, the key of
teachlab's records).

A study without ``[[sessions]]`` asks the database nothing here.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from app.design import StudyDesign
from app.models import Participant, ReturnVisit
from app.services.errors import Conflict, NotFound
from app.services.events import append_event
from app.services.protocol import new_completion_code
from app.session_design import SessionPlan

RETURN_KEY_BYTES = 24

_VISIT = select(ReturnVisit).where(
    ReturnVisit.participant_id == bindparam("participant_id"),
    ReturnVisit.session == bindparam("session"),
)


@dataclass(frozen=True)
class SessionState:
    """Where a participant stands among the study's visits."""

    session: int  # the session they are in, or wait for
    sessions_total: int
    visit: ReturnVisit | None  # the return visit of ``session`` (None in session 1)

    @property
    def waiting(self) -> bool:
        """Between sessions: the next one has not been started (nor closed)."""
        return self.visit is not None and self.visit.returned_at is None and not self.closed

    @property
    def closed(self) -> bool:
        return self.visit is not None and self.visit.closed_at is not None


def session_state(session: Session, participant: Participant, design: StudyDesign) -> SessionState:
    """The participant's session and, past the first, its return visit."""
    if not design.sessions:
        return SessionState(session=1, sessions_total=1, visit=None)
    plan = SessionPlan.of(design)
    number = plan.session_of(participant.current_phase)
    visit = None
    if number > 1:
        visit = session.scalar(_VISIT, {"participant_id": participant.id, "session": number})
    return SessionState(session=number, sessions_total=plan.sessions_total, visit=visit)


def open_next_session(
    session: Session, participant: Participant, design: StudyDesign, phases_done: int, now: datetime
) -> ReturnVisit | None:
    """After ``phases_done`` phases with nothing more due, schedule the next visit if
    those phases end a session; the caller commits."""
    if not design.sessions or participant.completed_at is not None or phases_done < 1:
        return None
    plan = SessionPlan.of(design)
    finished = plan.session_of(phases_done)
    if finished == plan.sessions_total or plan.last_phase_of(finished) != phases_done:
        return None
    following = finished + 1
    if session.scalar(_VISIT, {"participant_id": participant.id, "session": following}):
        return None
    opens_at, closes_at = plan.visit(following).opens_after(now)
    visit = ReturnVisit(
        participant_id=participant.id,
        session=following,
        return_key=secrets.token_urlsafe(RETURN_KEY_BYTES),
        opens_at=opens_at,
        closes_at=closes_at,
    )
    session.add(visit)
    append_event(
        session,
        participant_id=participant.id,
        kind="session_finished",
        phase=phases_done,
        payload={
            "session": finished,
            "next_opens_at": opens_at.isoformat(),
            "next_closes_at": closes_at.isoformat(),
        },
        created_at=now,
    )
    return visit


def start_due_session(
    session: Session, participant: Participant, design: StudyDesign, now: datetime
) -> bool:
    """Start the session the participant waits for if it has opened; commits. Whether
    anything changed: a return (late or not), or the study closed to a late one."""
    state = session_state(session, participant, design)
    if state.visit is None or not state.waiting or now < state.visit.opens_at:
        return False
    # Locked and read afresh (PostgreSQL; SQLite has one writer at a time): two tabs
    # reloading at once start the session once.
    visit = session.scalars(
        _VISIT.with_for_update().execution_options(populate_existing=True),
        {"participant_id": participant.id, "session": state.session},
    ).one()
    if visit.returned_at is not None or visit.closed_at is not None:
        session.commit()
        return False
    visit.returned_at = now
    visit.late = now > visit.closes_at
    rule = SessionPlan.of(design).visit(state.session).late
    append_event(
        session,
        participant_id=participant.id,
        kind="session_returned",
        phase=participant.current_phase,
        payload={"session": state.session, "late": visit.late, "rule": rule},
        created_at=now,
    )
    if visit.late and rule == "closed":
        visit.closed_at = now
        participant.completion_code = new_completion_code()
        append_event(
            session,
            participant_id=participant.id,
            kind="session_closed",
            phase=participant.current_phase,
            payload={"session": state.session},
            created_at=now,
        )
    session.commit()
    return True


def require_session_open(session: Session, participant: Participant, design: StudyDesign) -> None:
    """Refuse a trial action between sessions, or after the study closed (409)."""
    if not design.sessions:
        return
    state = session_state(session, participant, design)
    if state.visit is None:
        return
    if state.closed:
        raise Conflict(f"session {state.session} closed: you came back after its window")
    if state.waiting:
        raise Conflict(
            f"session {state.session} opens at {state.visit.opens_at.isoformat()}; "
            "ask for your state (GET /api/participants/me) once it has opened to begin it"
        )


def _participant_of_key(session: Session, key: str) -> Participant | None:
    """The participant whose return link has ``key``, or whose recruiter id it is."""
    visit = session.scalar(select(ReturnVisit).where(ReturnVisit.return_key == key))
    if visit is not None:
        return session.get(Participant, visit.participant_id)
    return session.scalar(select(Participant).where(Participant.external_id == key))


def participant_by_return_key(session: Session, design: StudyDesign, key: str) -> Participant:
    """The participant whose return link has ``key``, or whose recruiter id it is.

    Only a participant who has finished a session and neither completed the study nor
    been closed signs in this way (404 otherwise, saying nothing of who exists).
    """
    refused = NotFound("this return link is not valid (or the study is over for it)")
    if not design.sessions:
        raise refused
    participant = _participant_of_key(session, key)
    if participant is None or participant.completed_at is not None:
        raise refused
    visits = session.scalars(
        select(ReturnVisit).where(ReturnVisit.participant_id == participant.id)
    ).all()
    if not visits or any(visit.closed_at is not None for visit in visits):
        raise refused
    return participant


@dataclass(frozen=True)
class FinishedPart:
    """A participant whose part in the study is over, as their return link finds them."""

    completion_code: str | None
    closed: ReturnVisit | None  # the visit that closed to their late return, if it did


def finished_by_return_key(session: Session, design: StudyDesign, key: str) -> FinishedPart | None:
    """The participant whose return link (or recruiter id) is ``key`` if their part is over:
    the study completed, or closed to a late return; None for anyone else, or no one.

    Their link is kept after the last session so that it can say they finished, and give
    the code they may need again, rather than call itself mistyped.
    """
    if not design.sessions:
        return None
    participant = _participant_of_key(session, key)
    if participant is None:
        return None
    closed = session.scalar(
        select(ReturnVisit).where(
            ReturnVisit.participant_id == participant.id, ReturnVisit.closed_at.is_not(None)
        )
    )
    if participant.completed_at is None and closed is None:
        return None
    return FinishedPart(completion_code=participant.completion_code, closed=closed)


def latest_return_key(session: Session, participant: Participant) -> str | None:
    """The key of the participant's latest return link, if they have one."""
    return session.scalar(
        select(ReturnVisit.return_key)
        .where(ReturnVisit.participant_id == participant.id)
        .order_by(ReturnVisit.session.desc())
        .limit(1)
    )
