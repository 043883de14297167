"""Which contrasts a study's analysis tests, derived from the study design's phases.

SPEC section 5 names four comparisons of the default study, each the change later - earlier
of one participant's measure: guidance P1 -> P3 (S1), retention P1 -> P5 (S1),
generalisation P2 -> P6 (S2) and transfer P2 -> P4 (S2), plus a baseline check of the phases
before any guidance (P1, P2). They follow from the phase table by these rules, so a study
with another phase order gets the analogous comparisons:

- guidance: the guided skill's first phase -> the guided phase;
- retention: the guided skill's first phase -> its last phase after the guided one;
- generalisation: every other skill's first phase -> its last phase after the guided one;
- transfer: every other skill's first phase -> its first phase after the guided one, when
  that is not already the generalisation phase;
- baseline: every phase before the first guided phase.

A phase is guided where some group may ask for the score, or where the groups' feedback
differs (SPEC section 7: the optimal action shown to one group only); feedback that every
group gets alike, such as a replay for all, guides no one.

Each comparison is tested on both measures of :data:`~app.analysis.records.MEASURES`. A study
file's ``[[comparisons]]`` replace the derived ones (:func:`plan_from_design`): each names its
measures and its two trials, and the baseline check then covers the measures they name.

The plan also knows each phase's trials and kind of demonstration (SPEC section 7): a phase
of several trials is drawn as a learning curve (:mod:`app.analysis.curves`) on the measures
that apply to its demonstration.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from app.analysis.records import MEASURE_LABELS, MEASURES

if TYPE_CHECKING:
    from app.design import StudyDesign
    from app.phase_design import PhaseDesign


@dataclass(frozen=True)
class Comparison:
    """The change ``later - earlier`` of each of ``measures`` between two trials.

    ``earlier`` and ``later`` are phase numbers, ``earlier_trial`` and ``later_trial`` the
    trials within them (1-based); ``skill`` is the skill taught, ``"S1 -> S2"`` when the two
    trials teach different ones.
    """

    name: str
    skill: str
    earlier: int
    later: int
    measures: tuple[str, ...] = tuple(MEASURES)
    earlier_trial: int = 1
    later_trial: int = 1

    @property
    def label(self) -> str:
        earlier = trial_label(self.earlier, self.earlier_trial)
        later = trial_label(self.later, self.later_trial)
        return f"{self.name}: {earlier} -> {later} ({self.skill})"


def trial_label(phase: int, trial: int) -> str:
    """``P3`` for a phase's first trial, ``P3 trial 8`` for another."""
    return f"P{phase}" if trial == 1 else f"P{phase} trial {trial}"


@dataclass(frozen=True)
class AnalysisPlan:
    """The phases of a study and the contrasts its analysis tests.

    Parameters
    ----------
    phase_skills : tuple of str
        The skill of phase 1, 2, ... in order.
    comparisons : tuple of Comparison
        The changes compared between the groups.
    baseline_phases : tuple of int
        Phases whose levels are compared between the groups to check the randomisation.
    baseline_measures : tuple of str
        The measures of that check.
    phase_trials : tuple of int
        The trials of phase 1, 2, ...; empty: one trial each (the paper's).
    phase_demonstrations : tuple of str
        ``"states"`` or ``"actions"`` per phase; empty: states throughout (the paper's).
    """

    phase_skills: tuple[str, ...]
    comparisons: tuple[Comparison, ...]
    baseline_phases: tuple[int, ...]
    baseline_measures: tuple[str, ...] = tuple(MEASURES)
    phase_trials: tuple[int, ...] = ()
    phase_demonstrations: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # One form for the paper's shape (a trial per phase, states throughout), so that a
        # plan read from a study file equals the plan of its phase table alone.
        if all(trials == 1 for trials in self.phase_trials):
            object.__setattr__(self, "phase_trials", ())
        if all(demonstration == "states" for demonstration in self.phase_demonstrations):
            object.__setattr__(self, "phase_demonstrations", ())

    def skill_of(self, phase: int) -> str:
        return self.phase_skills[phase - 1]

    def trials_of(self, phase: int) -> int:
        return self.phase_trials[phase - 1] if self.phase_trials else 1

    def demonstration_of(self, phase: int) -> str:
        return self.phase_demonstrations[phase - 1] if self.phase_demonstrations else "states"

    @property
    def multi_trial_phases(self) -> tuple[int, ...]:
        """The phases of more than one trial, in order: each is drawn as a learning curve."""
        return tuple(p for p in range(1, len(self.phase_skills) + 1) if self.trials_of(p) > 1)


def plan_from_phases(phase_skills: Sequence[str], guided_phases: Collection[int]) -> AnalysisPlan:
    """Derive the comparisons and baseline phases from a phase table (rules in the module doc).

    Parameters
    ----------
    phase_skills : sequence of str
        The skill of each phase, phase 1 first.
    guided_phases : collection of int
        The 1-based phases in which some group is guided.

    Raises
    ------
    ValueError
        When a guided phase number is not a phase of the study.
    """
    skills = tuple(phase_skills)
    unknown = sorted(p for p in guided_phases if not 1 <= p <= len(skills))
    if unknown:
        raise ValueError(f"guided phase(s) {unknown} not among phases 1..{len(skills)}")
    if not guided_phases:
        return AnalysisPlan(skills, (), tuple(range(1, len(skills) + 1)))
    guided = min(guided_phases)
    guided_skill = skills[guided - 1]
    comparisons: list[Comparison] = []
    for skill in dict.fromkeys(skills):
        phases = [i for i, s in enumerate(skills, start=1) if s == skill]
        first = phases[0]
        after = [p for p in phases if p > guided and p not in guided_phases]
        if skill == guided_skill:
            if first < guided:
                comparisons.append(Comparison("guidance", skill, first, guided))
                if after:
                    comparisons.append(Comparison("retention", skill, first, after[-1]))
        elif first < guided and after:
            comparisons.append(Comparison("generalisation", skill, first, after[-1]))
            if after[0] != after[-1]:
                comparisons.append(Comparison("transfer", skill, first, after[0]))
    order = ("guidance", "retention", "generalisation", "transfer")
    comparisons.sort(key=lambda c: (order.index(c.name), c.earlier))
    return AnalysisPlan(skills, tuple(comparisons), tuple(range(1, guided)))


def plan_from_design(design: StudyDesign) -> AnalysisPlan:
    """The analysis plan of a study design: its ``[[comparisons]]``, or the comparisons its
    phases' skills and guided phases give (:func:`plan_from_phases`), with its phases'
    trials and demonstrations."""
    derived = replace(
        plan_from_phases(
            [phase.skill for phase in design.phases],
            {
                number
                for number, phase in enumerate(design.phases, start=1)
                if phase.score_groups or _groups_differ(phase, design.groups)
            },
        ),
        phase_trials=tuple(phase.trials for phase in design.phases),
        phase_demonstrations=tuple(phase.demonstration for phase in design.phases),
    )
    if not design.comparisons:
        return derived
    comparisons = tuple(
        Comparison(
            name=c.name,
            skill=_skills(derived, c.earlier.phase, c.later.phase),
            earlier=c.earlier.phase,
            later=c.later.phase,
            measures=tuple(c.measures),
            earlier_trial=c.earlier.trial,
            later_trial=c.later.trial,
        )
        for c in design.comparisons
    )
    named = {measure for c in comparisons for measure in c.measures}
    return replace(
        derived,
        comparisons=comparisons,
        baseline_measures=tuple(m for m in MEASURE_LABELS if m in named),
    )


def _groups_differ(phase: PhaseDesign, groups: Sequence[str]) -> bool:
    """Whether some group gets feedback in the phase that another does not (the follow-up's
    optimal action for the target group only, say): a phase of guidance like the score's."""
    return len({frozenset(phase.feedback_of(group)) for group in groups}) > 1


def _skills(plan: AnalysisPlan, earlier: int, later: int) -> str:
    first, second = plan.skill_of(earlier), plan.skill_of(later)
    return first if first == second else f"{first} -> {second}"
