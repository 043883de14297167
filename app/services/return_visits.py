"""The experimenter's view of return visits: who is due, overdue and back, per session.

Each row is one participant's visit after their first: ``waiting`` (it has not opened),
``due`` (open now), ``overdue`` (its window passed without them), ``returned``, ``late``
(returned after the window, which the study allowed) or ``closed`` (returned after the
window of a study that closes then). The return links are the ones to send, also as a CSV
for a recruiter's messaging tool (Prolific's bulk messages take a list of ids).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from datetime import datetime
from typing import Literal

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Participant, ReturnVisit

VisitStatus = Literal["waiting", "due", "overdue", "returned", "late", "closed"]
#: The statuses whose participants are sent their link (those still expected back).
TO_SEND: tuple[VisitStatus, ...] = ("waiting", "due", "overdue")
CSV_COLUMNS = (
    "session",
    "status",
    "participant_id",
    "external_id",
    "group",
    "opens_at",
    "closes_at",
    "return_link",
)


@dataclass(frozen=True)
class ReturnVisitRow:
    session: int
    status: VisitStatus
    participant_id: int
    external_id: str | None
    group: str
    opens_at: datetime
    closes_at: datetime
    returned_at: datetime | None
    return_link: str


def visit_status(visit: ReturnVisit, now: datetime) -> VisitStatus:
    if visit.closed_at is not None:
        return "closed"
    if visit.returned_at is not None:
        return "late" if visit.late else "returned"
    if now < visit.opens_at:
        return "waiting"
    return "due" if now <= visit.closes_at else "overdue"


def return_visit_rows(session: Session, now: datetime, base_url: str) -> list[ReturnVisitRow]:
    """Every return visit, by session and then by when it opens."""
    rows = session.execute(
        select(ReturnVisit, Participant.external_id, Participant.group)
        .join(Participant, ReturnVisit.participant_id == Participant.id)
        .order_by(ReturnVisit.session, ReturnVisit.opens_at, ReturnVisit.participant_id)
    ).all()
    return [
        ReturnVisitRow(
            session=visit.session,
            status=visit_status(visit, now),
            participant_id=visit.participant_id,
            external_id=external_id,
            group=group,
            opens_at=visit.opens_at,
            closes_at=visit.closes_at,
            returned_at=visit.returned_at,
            return_link=f"{base_url.rstrip('/')}/return/{visit.return_key}",
        )
        for visit, external_id, group in rows
    ]


def return_links_csv(rows: list[ReturnVisitRow]) -> str:
    """The links to send (participants still expected back), one row each, UTC times."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for row in rows:
        if row.status not in TO_SEND:
            continue
        writer.writerow(
            [
                row.session,
                row.status,
                row.participant_id,
                row.external_id or "",
                row.group,
                row.opens_at.isoformat(),
                row.closes_at.isoformat(),
                row.return_link,
            ]
        )
    return out.getvalue()
