"""Learning curves: a measure by trial of a phase of several trials, mean and sd per group.

SPEC section 7 lets a phase hold several trials, a training block. Such a phase is drawn as
each measure against the trial number: per trial and group the mean and the sd (ddof = 1) of
every participant's value, before any outlier rule, as the per-phase table summarises a phase
of one trial. A curve is drawn for every measure that applies to the phase's demonstration
(:data:`~app.comparison_design.MEASURE_DEMONSTRATIONS`: ``|det Phibar|`` to states, the
action error to actions, E_RMSE and E_l2 to both) and that the phase's records carry: a record
without the measure (an older export without E_l2, say) is left out of that curve, and a
measure none of them carries has no curve.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from app.analysis.plan import AnalysisPlan
from app.analysis.records import SubmissionRecord
from app.analysis.summary import Summary, summarise
from app.comparison_design import MEASURE_DEMONSTRATIONS


@dataclass(frozen=True)
class CurvePoint:
    """One group's values of a measure in one trial: their summary and the diverged count."""

    trial: int
    group: str
    summary: Summary
    n_diverged: int


@dataclass(frozen=True)
class LearningCurve:
    """A measure by trial in phase ``phase`` of ``trials`` trials.

    ``points`` holds every trial 1..trials in order and, within a trial, every group in the
    analysis's order (a trial nobody has reached yet has n = 0).
    """

    phase: int
    skill: str
    measure: str
    trials: int
    points: tuple[CurvePoint, ...]

    def of_group(self, group: str) -> tuple[CurvePoint, ...]:
        """The group's points, trial 1 first."""
        return tuple(point for point in self.points if point.group == group)


def applicable_measures(demonstration: str) -> tuple[str, ...]:
    """The measures of a trial of this kind of demonstration, in the report's order (that of
    :data:`~app.analysis.records.MEASURE_LABELS` and of the study file's measures)."""
    return tuple(
        measure for measure, kinds in MEASURE_DEMONSTRATIONS.items() if demonstration in kinds
    )


def learning_curves(
    records: Sequence[SubmissionRecord], plan: AnalysisPlan, groups: Sequence[str]
) -> tuple[LearningCurve, ...]:
    """The curves of every phase of several trials (module doc), phase by phase, each
    phase's measures in the report's order."""
    curves: list[LearningCurve] = []
    for phase in plan.multi_trial_phases:
        in_phase = [r for r in records if r.phase == phase]
        trials = plan.trials_of(phase)
        for measure in applicable_measures(plan.demonstration_of(phase)):
            measured = [r for r in in_phase if r.measure(measure) is not None]
            if not measured:
                continue
            points = tuple(
                _point(measured, measure, trial, group)
                for trial in range(1, trials + 1)
                for group in groups
            )
            curves.append(LearningCurve(phase, plan.skill_of(phase), measure, trials, points))
    return tuple(curves)


def _point(records: Sequence[SubmissionRecord], measure: str, trial: int, group: str) -> CurvePoint:
    cell = [r for r in records if r.trial == trial and r.group == group]
    values = [value for r in cell if (value := r.measure(measure)) is not None]
    return CurvePoint(trial, group, summarise(values), sum(r.diverged for r in cell))
