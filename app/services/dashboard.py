"""What the experimenter's dashboard shows: progress, results so far, one participant.

Progress is counted in the database (``GROUP BY``), so it stays cheap for a study of
thousands. A participant who has not finished is *active* while their last request is
younger than the design's inactivity timeout and *dropped out* after it, the same rule
that frees their place in the group balance. In a study with ``[[sessions]]`` a
participant who has finished a session is not gone: until the next one's window closes
they are *waiting* (not open yet, or due), after it *overdue* if the study lets a late one
go on, or *closed* if it does not (and once a late return has closed them). Only who
stops inside a session is dropped out. The experimenter's previews
(:mod:`app.services.previews`) are left out of every number here.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from datetime import datetime, timedelta
from typing import Any, Literal, cast

from sqlalchemy import ColumnElement, case, func, select
from sqlalchemy.orm import Session

from app.analysis import MEASURES, StudyAnalysis, SubmissionRecord, analyse
from app.analysis.curves import applicable_measures
from app.analysis.plan import plan_from_design
from app.db import utcnow
from app.design import StudyDesign
from app.models import Event, Participant, ReturnVisit, Submission
from app.services.previews import real_participants
from app.session_design import SessionPlan
from app.teaching import get_robot

Status = Literal["completed", "active", "dropped_out", "waiting", "overdue", "closed"]

#: Participants listed under "recent activity" on the dashboard.
RECENT_LIMIT = 25
#: The largest id a participant can have: ids are INTEGER columns, 32-bit on PostgreSQL.
MAX_ID = 2**31 - 1
#: Events listed on a participant's page at most (a participant makes a few dozen).
EVENT_LIMIT = 2000


def participant_status(design: StudyDesign, now: datetime) -> ColumnElement[str]:
    """A participant's :data:`Status` at ``now``, as SQL, so that counting is a GROUP BY.

    ``completed`` once finished; in a study with sessions, then what their return visit
    makes of them (:func:`_between_sessions`); else ``active`` if seen within the
    inactivity timeout, and ``dropped_out`` after it.
    """
    whens: list[tuple[ColumnElement[bool], str]] = [
        (Participant.completed_at.is_not(None), "completed")
    ]
    if design.sessions:
        whens += _between_sessions(design, now)
    whens.append((Participant.last_seen_at >= inactivity_cutoff(design, now), "active"))
    return case(*whens, else_="dropped_out")


def _between_sessions(design: StudyDesign, now: datetime) -> list[tuple[ColumnElement[bool], str]]:
    """``closed``, ``overdue`` and ``waiting``, in that order of precedence, as SQL.

    Closed: a late return closed them, or the window of a visit whose rule is ``closed``
    passed without them (coming back would close them). Overdue: the window passed and
    the study lets them go on. Waiting: their next session has not begun.
    """
    plan = SessionPlan.of(design)
    closing = [n for n in range(2, plan.sessions_total + 1) if plan.visit(n).late == "closed"]
    visits = select(ReturnVisit.participant_id).where(ReturnVisit.participant_id == Participant.id)
    pending = visits.where(ReturnVisit.returned_at.is_(None), ReturnVisit.closed_at.is_(None))
    past_window = pending.where(ReturnVisit.closes_at < now)
    closed: ColumnElement[bool] = visits.where(ReturnVisit.closed_at.is_not(None)).exists()
    if closing:
        closed = closed | past_window.where(ReturnVisit.session.in_(closing)).exists()
    return [(closed, "closed"), (past_window.exists(), "overdue"), (pending.exists(), "waiting")]


def inactivity_cutoff(design: StudyDesign, now: datetime) -> datetime:
    """The moment before which an unfinished participant counts as dropped out."""
    return now - timedelta(minutes=design.inactivity_timeout_minutes)


@dataclass(frozen=True)
class Counts:
    participants: int = 0
    completed: int = 0
    active: int = 0
    dropped_out: int = 0


@dataclass(frozen=True)
class SessionCounts(Counts):
    """:class:`Counts` of a study with sessions: who is between them, too."""

    waiting: int = 0
    overdue: int = 0
    closed: int = 0


@dataclass(frozen=True)
class PhaseProgress:
    """Per group: active participants working on the phase now, and submissions made."""

    phase: int
    skill: str
    guided_groups: tuple[str, ...]
    in_phase: dict[str, int]
    submitted: dict[str, int]


@dataclass(frozen=True)
class RecentParticipant:
    id: int
    external_id: str | None
    group: str
    phase: int
    status: Status
    last_seen_at: datetime


@dataclass(frozen=True)
class Progress:
    generated_at: datetime
    inactivity_timeout_minutes: float
    groups: tuple[str, ...]
    totals: Counts
    by_group: dict[str, Counts]
    phases: tuple[PhaseProgress, ...]
    recent: tuple[RecentParticipant, ...]


def progress(session: Session, design: StudyDesign, now: datetime | None = None) -> Progress:
    """Participants by group and phase; completed, active, dropped out (and with
    sessions waiting, overdue and closed)."""
    now = now or utcnow()
    status = participant_status(design, now)
    statuses = select(Participant.group, status.label("status")).where(real_participants())
    by_status = statuses.subquery()
    per_group: dict[str, dict[str, int]] = {}
    for group, of_status, count in session.execute(
        select(by_status.c.group, by_status.c.status, func.count()).group_by(
            by_status.c.group, by_status.c.status
        )
    ):
        per_group.setdefault(group, {})[of_status] = count
    groups = tuple(design.groups) + tuple(sorted(set(per_group) - set(design.groups)))
    kind = SessionCounts if design.sessions else Counts
    by_group = {
        group: kind(
            sum(per_group.get(group, {}).values()),
            **{
                f.name: per_group.get(group, {}).get(f.name, 0)
                for f in fields(kind)
                if f.name != "participants"
            },
        )
        for group in groups
    }
    totals = kind(*(sum(getattr(c, f.name) for c in by_group.values()) for f in fields(kind)))

    in_phase = _count_by_group_and_phase(
        session,
        select(Participant.group, Participant.current_phase, func.count())
        .where(status == "active", real_participants())
        .group_by(Participant.group, Participant.current_phase),
    )
    # A phase counts as submitted once its last trial is (the paper's phases have one).
    last_trials = (
        (Submission.trial == case(_last_trials(design), value=Submission.phase, else_=1),)
        if design.has_multi_trial_phase
        else ()
    )
    submitted = _count_by_group_and_phase(
        session,
        select(Participant.group, Submission.phase, func.count())
        .join(Submission.participant)
        .where(real_participants(), *last_trials)
        .group_by(Participant.group, Submission.phase),
    )
    phases = tuple(
        PhaseProgress(
            phase=number,
            skill=phase.skill,
            guided_groups=phase.score_groups,
            in_phase={g: in_phase.get((g, number), 0) for g in groups},
            submitted={g: submitted.get((g, number), 0) for g in groups},
        )
        for number, phase in enumerate(design.phases, start=1)
    )
    recent_rows = session.execute(
        select(Participant, status)
        .where(real_participants())
        .order_by(Participant.last_seen_at.desc())
        .limit(RECENT_LIMIT)
    ).all()
    recent = tuple(
        RecentParticipant(
            p.id, p.external_id, p.group, p.current_phase, cast(Status, of_status), p.last_seen_at
        )
        for p, of_status in recent_rows
    )
    return Progress(
        now, design.inactivity_timeout_minutes, groups, totals, by_group, phases, recent
    )


def _last_trials(design: StudyDesign) -> dict[int, int]:
    """Each phase's number mapped to its last trial."""
    return {number: phase.trials for number, phase in enumerate(design.phases, start=1)}


def _count_by_group_and_phase(session: Session, query: Any) -> dict[tuple[str, int], int]:
    return {(group, phase): count for group, phase, count in session.execute(query)}


@dataclass(frozen=True)
class MeasureCell:
    """One group's measure in one phase so far: n, mean and sd (ddof = 1)."""

    group: str
    n: int
    mean: float | None
    sd: float | None
    n_diverged: int


@dataclass(frozen=True)
class PhaseResults:
    """A trial's cells; ``trial`` is None in a phase of one trial (the paper's), where the
    API leaves it out (:func:`results_json`)."""

    phase: int
    skill: str
    measures: dict[str, tuple[MeasureCell, ...]]
    trial: int | None = None


@dataclass(frozen=True)
class Results:
    groups: tuple[str, ...]
    measures: dict[str, str]
    n_submissions: int
    n_diverged: int
    phases: tuple[PhaseResults, ...]


def submission_records(session: Session) -> list[SubmissionRecord]:
    """Every participant's submission as the analysis reads it (participant ids as strings;
    previews left out)."""
    rows = session.execute(
        select(
            Submission.participant_id,
            Participant.group,
            Submission.phase,
            Submission.abs_det_phibar,
            Submission.e_rmse,
            Submission.diverged,
            Submission.e_l2,
            Submission.trial,
            Submission.action_error,
        )
        .join(Submission.participant)
        .where(real_participants())
        .order_by(Submission.participant_id, Submission.phase, Submission.trial)
    )
    return [
        SubmissionRecord(
            str(pid),
            group,
            phase,
            abs_det,
            e_rmse,
            bool(diverged),
            trial=trial,
            e_l2=e_l2,
            action_error=action_error,
        )
        for pid, group, phase, abs_det, e_rmse, diverged, e_l2, trial, action_error in rows
    ]


def _cell_statistics(session: Session) -> dict[tuple[int, int, str], dict[str, Any]]:
    """Per (phase, trial, group): n, diverged count, and per measure the mean and sum of
    squares (a training block's trials apart: pooled, its start and its end would mix).

    Two passes in the database, as a careful sd is computed: first the cell means, then
    ``sum((x - mean)^2)`` against them, so no row is loaded into Python and a poll costs
    about the same for a study of 100 or of 10,000.
    """
    columns = {measure: getattr(Submission, measure) for measure in MEASURES}
    cells = (
        select(
            Submission.phase,
            Submission.trial,
            Participant.group,
            func.count().label("n"),
            func.sum(case((Submission.diverged, 1), else_=0)).label("n_diverged"),
            *(func.avg(column).label(f"mean_{m}") for m, column in columns.items()),
        )
        .join(Submission.participant)
        .where(real_participants())
        .group_by(Submission.phase, Submission.trial, Participant.group)
        .subquery()
    )
    spread = (
        select(
            cells,
            *(
                func.sum((column - cells.c[f"mean_{m}"]) * (column - cells.c[f"mean_{m}"])).label(
                    f"ss_{m}"
                )
                for m, column in columns.items()
            ),
        )
        .select_from(Submission)
        .join(Participant, Submission.participant_id == Participant.id)
        .join(
            cells,
            (cells.c.phase == Submission.phase)
            & (cells.c.trial == Submission.trial)
            & (cells.c.group == Participant.group),
        )
        .where(real_participants())
        .group_by(*cells.c)
    )
    return {(row.phase, row.trial, row.group): row._asdict() for row in session.execute(spread)}


def _measure_cell(
    group: str, stats: dict[str, Any] | None, measure: str, *, applies: bool = True
) -> MeasureCell:
    """n, mean and the sample sd ``sqrt(sum((x - mean)^2) / (n - 1))``, None where undefined
    (or where the measure does not ``apply`` to the trial)."""
    if stats is None:
        return MeasureCell(group, 0, None, None, 0)
    n = int(stats["n"])
    if not applies:
        return MeasureCell(group, n, None, None, int(stats["n_diverged"]))
    sd = math.sqrt(max(stats[f"ss_{measure}"], 0.0) / (n - 1)) if n > 1 else None
    return MeasureCell(group, n, float(stats[f"mean_{measure}"]), sd, int(stats["n_diverged"]))


def results(session: Session, design: StudyDesign) -> Results:
    """|det Phibar| and E_RMSE by group and trial so far: n, mean, sd (ddof = 1), diverged.

    One entry per phase of one trial, one per trial of a phase of several. The numbers are
    those of the analysis's per-phase summary and learning curves (before any outlier rule),
    computed in the database because the dashboard asks for them every few seconds. A
    measure that does not apply to the phase's demonstration (|det Phibar| of the states an
    actions trial gives) has no mean and no sd there.
    """
    cells = _cell_statistics(session)
    phases = tuple(
        PhaseResults(
            number,
            phase.skill,
            {
                measure: tuple(
                    _measure_cell(
                        group,
                        cells.get((number, trial, group)),
                        measure,
                        applies=measure in applicable_measures(phase.demonstration),
                    )
                    for group in design.groups
                )
                for measure in MEASURES
            },
            trial=trial if phase.trials > 1 else None,
        )
        for number, phase in enumerate(design.phases, start=1)
        for trial in range(1, phase.trials + 1)
    )
    return Results(
        groups=tuple(design.groups),
        measures=dict(MEASURES),
        n_submissions=sum(int(c["n"]) for c in cells.values()),
        n_diverged=sum(int(c["n_diverged"]) for c in cells.values()),
        phases=phases,
    )


def results_json(results: Results) -> dict[str, Any]:
    """``results`` as the API answers it: an entry's ``trial`` only in a phase of several."""
    data = asdict(results)
    for entry in data["phases"]:
        if entry["trial"] is None:
            del entry["trial"]
    return data


def live_analysis(session: Session, design: StudyDesign) -> StudyAnalysis | None:
    """SPEC section 5's analysis of every submission so far; None before the first one."""
    records = submission_records(session)
    if not records:
        return None
    return analyse(records, plan_from_design(design), design.groups)


def find_participant(session: Session, query: str) -> int | None:
    """The id of the participant ``query`` names: their recruiter id, or ``12`` / ``#12``."""
    text = query.strip()
    found = session.scalar(select(Participant.id).where(Participant.external_id == text))
    number = text.removeprefix("#")
    # A number beyond a 64-bit id names nobody (and would overflow the database's integer).
    if found is None and number.isdigit() and int(number) <= MAX_ID:
        found = session.scalar(select(Participant.id).where(Participant.id == int(number)))
    return found


def participant_detail(
    session: Session, design: StudyDesign, participant_id: int, now: datetime | None = None
) -> dict[str, Any] | None:
    """A participant's record, submissions, every score check in order and their timings.

    None when there is no such participant.
    """
    participant = session.get(Participant, participant_id)
    if participant is None:
        return None
    status = session.scalar(
        select(participant_status(design, now or utcnow())).where(Participant.id == participant_id)
    )
    events = session.scalars(
        select(Event)
        .where(Event.participant_id == participant_id)
        .order_by(Event.id)
        .limit(EVENT_LIMIT)
    ).all()
    score_checks = [
        {"phase": e.phase, "created_at": e.created_at, **(e.payload or {})}
        for e in events
        if e.kind == "score_check"
    ]
    return {
        "participant": {
            "id": participant.id,
            "external_id": participant.external_id,
            "recruiter_params": participant.recruiter_params,
            "group": participant.group,
            "current_phase": participant.current_phase,
            "phases_total": design.phases_total,
            "status": status,
            "assigned_at": participant.assigned_at,
            "created_at": participant.created_at,
            "consented_at": participant.consented_at,
            "last_seen_at": participant.last_seen_at,
            "completed_at": participant.completed_at,
            "completion_code": participant.completion_code,
            "preview": participant.is_preview,
        },
        "submissions": [_submission(s) for s in participant.submissions],
        "score_checks": score_checks,
        "events": [
            {"kind": e.kind, "phase": e.phase, "created_at": e.created_at, "payload": e.payload}
            for e in events
        ],
        "events_truncated": len(events) == EVENT_LIMIT,
    }


def _submission(s: Submission) -> dict[str, Any]:
    robot = get_robot(s.robot)
    pendulum = s.robot == "pendulum"
    return {
        "phase": s.phase,
        "trial": s.trial,
        "session": s.session,
        "skill": s.skill,
        "guided": s.guided,
        "demonstration": s.demonstration,
        "points": [dict(zip(robot.coordinate_names, point, strict=True)) for point in s.points],
        "actions": None if s.actions is None else [robot.named_action(row) for row in s.actions],
        "action_bound": s.action_bound,
        "noise": s.noise,
        "abs_det_phibar": s.abs_det_phibar,
        "score": s.score,
        # The pendulum's (k, d) as it has always been shown; another robot's rows.
        "theta": {"k": s.theta_k, "d": s.theta_d} if pendulum else s.theta,
        "e_rmse": s.e_rmse,
        "e_l2": s.e_l2,
        "diverged": s.diverged,
        "shown_at": s.shown_at,
        "first_move_at": s.first_move_at,
        "submitted_at": s.submitted_at,
        "seconds_from_display": s.seconds_from_display,
        "seconds_from_first_move": s.seconds_from_first_move,
    }
