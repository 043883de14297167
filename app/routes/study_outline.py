"""What the consent page and the walk-through say of the study: read from the study file.

A participant agrees to what the study is, so both pages describe the design in use: what
each phase asks for (via points or actions at given states), its trials, the feedback, the
return visits and the questionnaires. The consent page is shown before a group is drawn: it
names the feedback every group gets, and only says that some depends on a group drawn at
random where the groups' feedback differs. The walk-through, after consent, names the
participant's own group's feedback and nothing of another group's.

A study whose phases are all of the paper's kind (via points, one trial, at most the score)
keeps the paper's words: :attr:`StudyOutline.beyond_the_paper` is false for it, and the
pages say what they said before.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.design import StudyDesign
from app.phase_design import FEEDBACK_KINDS, FeedbackKind


@dataclass(frozen=True)
class Block:
    """A phase of several trials: its number and its trials."""

    phase: int
    trials: int


@dataclass(frozen=True)
class FeedbackPlace:
    """The phases in which a kind of feedback is given (to everyone, or to one group)."""

    kind: FeedbackKind
    phases: tuple[int, ...]
    every_phase: bool


@dataclass(frozen=True)
class ReturnVisit:
    session: int
    after_days: float
    window_days: float


@dataclass(frozen=True)
class StudyOutline:
    """The study as the participant pages tell it."""

    beyond_the_paper: bool
    phases_total: int
    trials_total: int
    points_per_trial: int
    states_phases: tuple[int, ...]
    actions_phases: tuple[int, ...]
    given_states: int  # at the first actions phase (0 without one)
    blocks: tuple[Block, ...]
    feedback: tuple[FeedbackPlace, ...]  # every group's, or one group's (see `of`)
    group_dependent_phases: tuple[int, ...]  # for the consent page: who gets what differs
    groups_total: int
    return_visits: tuple[ReturnVisit, ...]
    questionnaires: int

    @classmethod
    def of(cls, design: StudyDesign, group: str | None = None) -> StudyOutline:
        """The outline of ``design``; its feedback is what every group gets (``group``
        None, for the consent page) or what ``group`` gets (the walk-through)."""
        numbers = range(1, design.phases_total + 1)
        kinds = {n: design.phase(n).demonstration for n in numbers}
        actions = tuple(n for n in numbers if kinds[n] == "actions")
        first_states = design.phase(actions[0]).given_states if actions else None
        return cls(
            beyond_the_paper=any(phase.beyond_the_paper for phase in design.phases),
            phases_total=design.phases_total,
            trials_total=sum(phase.trials for phase in design.phases),
            points_per_trial=design.points_per_trial,
            states_phases=tuple(n for n in numbers if kinds[n] == "states"),
            actions_phases=actions,
            given_states=len(first_states or ()),
            blocks=tuple(Block(n, design.trials_of(n)) for n in numbers if design.trials_of(n) > 1),
            feedback=_feedback_places(design, group),
            group_dependent_phases=tuple(
                n for n in numbers if len({design.feedback(n, g) for g in design.groups}) > 1
            ),
            groups_total=len(design.groups),
            return_visits=tuple(
                ReturnVisit(number, visit.after_days, visit.window_days)
                for number, visit in enumerate(design.sessions, start=2)
            ),
            questionnaires=len(design.questionnaires),
        )

    @property
    def sessions_total(self) -> int:
        return 1 + len(self.return_visits)

    def feedback_of(self, kind: FeedbackKind) -> FeedbackPlace | None:
        return next((place for place in self.feedback if place.kind == kind), None)


def _feedback_places(design: StudyDesign, group: str | None) -> tuple[FeedbackPlace, ...]:
    """Each kind of feedback and its phases: those where ``group`` gets it, or (None) those
    where every group does."""
    groups = design.groups if group is None else (group,)
    places = []
    for kind in FEEDBACK_KINDS:
        phases = tuple(
            n
            for n in range(1, design.phases_total + 1)
            if all(kind in design.feedback(n, g) for g in groups)
        )
        if phases:
            places.append(FeedbackPlace(kind, phases, len(phases) == design.phases_total))
    return tuple(places)
