"""Return visits in the study file: the sessions after the first, validated at load.

A study runs in one sitting unless it adds ``[[sessions]]`` tables, one per visit after
the first, in order. Each names its ``phases`` (consecutive phase numbers, following the
previous session's), ``after_days`` (how long after the previous session ended it opens)
and ``window_days`` (how long it stays open); both are days and may be fractions, so a
pilot can use minutes. ``late`` says what happens to a participant who comes back after
the window: ``"allowed"`` (the default) lets them go on and records the visit as late,
``"closed"`` ends their part with the ``closed`` completion outcome. Session 1 holds the
phases before the first ``[[sessions]]`` table's. ``refresher`` is a reminder of the task
that the page welcoming the participant back shows (paragraphs apart by a blank line), for
someone who last saw the task a week ago.

Questionnaires keep their places: one after the last phase of a session is asked before
the break, so ``after_phase = 4`` ends a first session of phases 1 to 4.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import TYPE_CHECKING, Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

if TYPE_CHECKING:
    from app.design import StudyDesign

Days = Annotated[float, Field(gt=0.0, le=3650.0, allow_inf_nan=False)]
LateRule = Literal["allowed", "closed"]
SECONDS_PER_DAY = 86400.0
REFRESHER_MAX_LENGTH = 4000


class SessionDesign(BaseModel):
    """A return visit: its phases, when it opens after the previous one, for how long."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    phases: tuple[Annotated[int, Field(ge=2)], ...] = Field(min_length=1)
    after_days: Days
    window_days: Days
    late: LateRule = "allowed"
    refresher: str | None = Field(default=None, min_length=1, max_length=REFRESHER_MAX_LENGTH)

    @field_validator("refresher")
    @classmethod
    def _says_something(cls, refresher: str | None) -> str | None:
        if refresher is not None and not refresher.strip():
            raise ValueError("must remind the participant of the task, got only spaces")
        return refresher

    @property
    def refresher_paragraphs(self) -> tuple[str, ...]:
        """The refresher's paragraphs: its text cut at blank lines, each on one line."""
        if self.refresher is None:
            return ()
        blocks = re.split(r"\n\s*\n", self.refresher.strip())
        return tuple(" ".join(block.split()) for block in blocks)

    def opens_after(self, finished_at: datetime) -> tuple[datetime, datetime]:
        """When the visit opens and closes for a participant whose previous session ended
        at ``finished_at``."""
        opens_at = finished_at + timedelta(days=self.after_days)
        return opens_at, opens_at + timedelta(days=self.window_days)


def session_problem(
    sessions: tuple[SessionDesign, ...], phases_total: int
) -> tuple[tuple[int | str, ...], str] | None:
    """Where and why ``sessions`` do not split phases 1..``phases_total`` into visits."""
    following = None
    for index, visit in enumerate(sessions):
        first = visit.phases[0]
        if list(visit.phases) != list(range(first, first + len(visit.phases))):
            return (
                ("sessions", index, "phases"),
                f"a session's phases must be consecutive numbers, got {list(visit.phases)}",
            )
        if following is not None and first != following:
            return (
                ("sessions", index, "phases"),
                f"must start at phase {following}, right after the previous session's, got {first}",
            )
        following = visit.phases[-1] + 1
    if following is not None and following != phases_total + 1:
        return (
            ("sessions", len(sessions) - 1, "phases"),
            f"the last session must end with the last phase ({phases_total}), got {following - 1}",
        )
    return None


@dataclass(frozen=True)
class SessionPlan:
    """Which phases each visit of a study holds (session 1 is every study's first)."""

    first_phases: tuple[int, ...]  # the first phase of each session, session 1 first
    phases_total: int
    returns: tuple[SessionDesign, ...]

    @classmethod
    def of(cls, design: StudyDesign) -> SessionPlan:
        returns = design.sessions
        firsts = (1, *(visit.phases[0] for visit in returns))
        return cls(first_phases=firsts, phases_total=design.phases_total, returns=returns)

    @property
    def sessions_total(self) -> int:
        return len(self.first_phases)

    def session_of(self, phase: int) -> int:
        """The 1-based session that holds ``phase``."""
        return sum(1 for first in self.first_phases if first <= phase)

    def first_phase_of(self, session: int) -> int:
        return self.first_phases[session - 1]

    def last_phase_of(self, session: int) -> int:
        if session == self.sessions_total:
            return self.phases_total
        return self.first_phases[session] - 1

    def visit(self, session: int) -> SessionDesign:
        """The ``[[sessions]]`` table of session 2, 3, ..."""
        return self.returns[session - 2]

    def with_day_seconds(self, seconds: float) -> tuple[SessionDesign, ...]:
        """The sessions with a day that lasts ``seconds`` (a pilot's shortened delays)."""
        scale = seconds / SECONDS_PER_DAY
        return tuple(
            visit.model_copy(
                update={
                    "after_days": visit.after_days * scale,
                    "window_days": visit.window_days * scale,
                }
            )
            for visit in self.returns
        )


def with_day_seconds(design: StudyDesign, seconds: float) -> StudyDesign:
    """``design`` with its return visits' delays in days of ``seconds`` each (a pilot)."""
    if not 0.0 < seconds <= SECONDS_PER_DAY:
        raise ValueError(f"a day must last more than 0 and at most 86400 seconds, got {seconds}")
    return design.model_copy(update={"sessions": SessionPlan.of(design).with_day_seconds(seconds)})
