"""Previews: the experimenter walks the study as a group's participant would.

A preview is a participant marked ``is_preview``, made for the group the experimenter chose
rather than by the assignment sequence: it takes no slot, so it never holds a place in the
group balance (and :func:`app.services.protocol.reclaim_slot` gives it none). Everything
else is a participant's: the same state machine, pages, score where that group gets it,
submissions and hash-chained events, which ``teachlab verify`` checks like any other. The
dashboard's counts, the analysis and the export leave previews out unless asked for them.

A jump to a phase starts a new preview of the same group at that phase (the questionnaires
placed before it come first, as for a participant arriving there), so a phase already
walked can be walked again while every stored row stays as it was: a submission is never
changed or deleted, so the log and the submissions keep agreeing.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import ColumnElement, false, select
from sqlalchemy.orm import Session

from app.db import begin_reading
from app.design import StudyDesign
from app.models import Participant
from app.services.errors import Conflict, InvalidInput
from app.services.events import append_event
from app.services.participants import NOISE_SEED_BITS, TOKEN_BYTES, Enrolment, hash_token

#: Only a preview row may be; a real participant's phase is moved only by submitting.
NOT_A_PREVIEW = "only a preview can jump to a phase; a participant moves on by submitting"


def start_preview(
    session: Session, design: StudyDesign, *, group: str, phase: int = 1, now: datetime
) -> Enrolment:
    """A new preview of ``group`` at ``phase``, consented, committed; its token.

    Raises
    ------
    InvalidInput
        When the study has no such group or phase.
    """
    if group not in design.groups:
        raise InvalidInput("group", f"must be one of {list(design.groups)}, got {group!r}")
    if not 1 <= phase <= design.phases_total:
        raise InvalidInput("phase", f"must be in 1..{design.phases_total}, got {phase}")
    token = secrets.token_urlsafe(TOKEN_BYTES)
    preview = Participant(
        token_hash=hash_token(token),
        recruiter_params={},
        group=group,
        assigned_at=now,
        noise_seed=secrets.randbits(NOISE_SEED_BITS),
        current_phase=phase,
        created_at=now,
        consented_at=now,
        last_seen_at=now,
        is_preview=True,
    )
    session.add(preview)
    session.flush()
    append_event(
        session,
        participant_id=preview.id,
        kind="preview_started",
        phase=phase,
        payload={"group": group},
        created_at=now,
    )
    session.commit()
    return Enrolment(preview, token, created=True)


def jump_preview(
    session: Session, preview: Participant, design: StudyDesign, *, phase: int, now: datetime
) -> Enrolment:
    """A new preview of ``preview``'s group at ``phase`` (see the module's note).

    Raises
    ------
    Conflict
        When ``preview`` is a participant, not a preview.
    InvalidInput
        When the study has no such phase.
    """
    if not preview.is_preview:
        raise Conflict(NOT_A_PREVIEW)
    return start_preview(session, design, group=preview.group, phase=phase, now=now)


@dataclass(frozen=True)
class PreviewView:
    """What the preview bar shows: the group previewed, its phase and the phases to jump to."""

    group: str
    phase: int
    phases: tuple[tuple[int, str], ...]  # (number, skill)


def preview_view(session: Session, token: str | None, design: StudyDesign) -> PreviewView | None:
    """The preview bar of the browser holding ``token``; None unless it holds a preview's."""
    if not token:
        return None
    begin_reading(session)
    found = session.execute(
        select(Participant.group, Participant.current_phase).where(
            Participant.token_hash == hash_token(token), Participant.is_preview
        )
    ).one_or_none()
    session.commit()
    if found is None:
        return None
    phases = tuple((number, phase.skill) for number, phase in enumerate(design.phases, start=1))
    return PreviewView(group=found.group, phase=found.current_phase, phases=phases)


def real_participants() -> ColumnElement[bool]:
    """A WHERE clause for the participants who count: every one but the previews."""
    return Participant.is_preview == false()
