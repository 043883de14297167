"""The statistics of SPEC section 5: group summaries, the outlier rule and the t-tests.

Every function takes plain numbers or :class:`~app.analysis.records.SubmissionRecord` rows
and returns frozen dataclasses whose fields are JSON-able (``dataclasses.asdict``); a
quantity that is undefined for the data (the sd of one value, a t of two constant groups)
is ``None``, never NaN. Distributions come from :mod:`scipy.stats`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.analysis.curves import LearningCurve, applicable_measures, learning_curves
from app.analysis.plan import AnalysisPlan, Comparison
from app.analysis.records import MEASURES, SubmissionRecord, TrialKey, records_by_participant
from app.analysis.summary import Summary, Values, finite_or_none, summarise

#: The paper's outlier rule: values beyond this many sd from their group's mean are removed.
OUTLIER_SDS = 3.0
#: Significance levels of the figure's stars, strictest first.
STAR_LEVELS: tuple[tuple[float, str], ...] = ((0.01, "**"), (0.05, "*"))


@dataclass(frozen=True)
class Outlier:
    """A value removed by the outlier rule, with whose it was."""

    participant_id: str
    value: float


def outlier_mask(values: Values, n_sd: float = OUTLIER_SDS) -> npt.NDArray[np.bool_]:
    """Flag the values outside ``mean +- n_sd * sd`` of all the values (sd with ddof = 1).

    One pass, as the paper states it: the mean and sd are those of the whole group, and a
    value exactly on the bound is kept. Fewer than two values, or values that are all equal,
    have no outliers.

    Returns
    -------
    ndarray of bool, shape (n,)
        True where the value is an outlier.
    """
    x = np.asarray(values, dtype=np.float64)
    if x.size < 2:
        return np.zeros(x.shape, dtype=bool)
    mean = float(x.mean())
    sd = float(x.std(ddof=1))
    return np.abs(x - mean) > n_sd * sd


@dataclass(frozen=True)
class TwoSampleTest:
    """Target minus control: Student's and Welch's two-tailed t-tests, Cohen's d, 95% CI.

    ``t, df, p`` are Student's test with the pooled variance, ``df = n1 + n2 - 2``;
    ``welch_t, welch_df, welch_p`` Welch's test with the Welch-Satterthwaite df;
    ``cohens_d = (mean1 - mean2) / s_pooled`` with
    ``s_pooled^2 = ((n1 - 1) s1^2 + (n2 - 1) s2^2) / (n1 + n2 - 2)``;
    ``ci_low, ci_high`` the 95% confidence interval of ``mean1 - mean2`` from Student's test;
    ``stars`` the figure's mark of Student's p (:func:`significance_stars`).
    """

    mean_difference: float
    t: float | None
    df: float
    p: float | None
    welch_t: float | None
    welch_df: float | None
    welch_p: float | None
    cohens_d: float | None
    ci_low: float | None
    ci_high: float | None
    stars: str


def significance_stars(p: float | None) -> str:
    """The figure's significance mark of a p-value: ``"**"``, ``"*"`` or ``""``."""
    if p is None:
        return ""
    return next((mark for level, mark in STAR_LEVELS if p < level), "")


def _constant(x: npt.NDArray[np.float64]) -> bool:
    """All values equal up to rounding: a spread below 1e-12 of their magnitude."""
    return float(np.ptp(x)) <= 1e-12 * max(1.0, float(np.abs(x).max()))


def two_sample_test(first: Values, second: Values) -> TwoSampleTest | None:
    """Compare two independent samples, ``first - second`` (formulas in :class:`TwoSampleTest`).

    Returns ``None`` when either sample has fewer than two values, as no test is defined.
    """
    a = np.asarray(first, dtype=np.float64)
    b = np.asarray(second, dtype=np.float64)
    if a.size < 2 or b.size < 2:
        return None
    difference = float(a.mean() - b.mean())
    df = a.size + b.size - 2
    pooled_sd = math.sqrt(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / df)
    if _constant(a) and _constant(b):
        # No t is defined; scipy would warn of cancellation and return NaN or a t made of
        # rounding errors (equal values computed along different paths differ in the last bit).
        return TwoSampleTest(
            difference, None, float(df), None, None, None, None, None, None, None, ""
        )
    # Imported here: scipy.stats takes seconds to import and the server needs it only when
    # an experimenter opens the analysis.
    from scipy import stats

    with warnings.catch_warnings():
        # scipy warns of cancellation whenever one sample is constant (e.g. two participants
        # who chose the same points); its variance is then exactly 0 and the test is sound.
        warnings.filterwarnings("ignore", "Precision loss occurred", RuntimeWarning)
        student = stats.ttest_ind(a, b, equal_var=True)
        welch = stats.ttest_ind(a, b, equal_var=False)
    interval = student.confidence_interval(confidence_level=0.95)
    return TwoSampleTest(
        mean_difference=difference,
        t=finite_or_none(student.statistic),
        df=float(df),
        p=finite_or_none(student.pvalue),
        welch_t=finite_or_none(welch.statistic),
        welch_df=finite_or_none(welch.df),
        welch_p=finite_or_none(welch.pvalue),
        cohens_d=finite_or_none(difference / pooled_sd),
        ci_low=finite_or_none(interval.low),
        ci_high=finite_or_none(interval.high),
        stars=significance_stars(finite_or_none(student.pvalue)),
    )


@dataclass(frozen=True)
class GroupSample:
    """One group's values of a contrast after the outlier rule.

    ``summary`` describes the kept values, ``removed`` the outliers, ``n_missing`` the
    group's participants who lack a trial the contrast needs (or its measure there) and
    ``n_diverged`` the kept participants with a diverged rollout in one of its trials.
    """

    group: str
    summary: Summary
    removed: tuple[Outlier, ...]
    n_missing: int
    n_diverged: int


@dataclass(frozen=True)
class Contrast:
    """A measure compared between the groups: a change between two trials or one level.

    ``earlier`` and ``later`` are phases, ``earlier_trial`` and ``later_trial`` the trials
    within them; ``earlier`` is ``None`` for a level (the baseline check of one phase
    ``later``). :func:`app.analysis.report.analysis_json` writes a trial only when it is not 1.
    """

    name: str
    label: str
    measure: str
    skill: str
    earlier: int | None
    later: int
    samples: tuple[GroupSample, ...]
    test: TwoSampleTest | None
    earlier_trial: int | None = None
    later_trial: int = 1


@dataclass(frozen=True)
class PhaseSummary:
    """A measure of one group in a phase of one trial, before any outlier rule (a phase of
    several trials is a :class:`~app.analysis.curves.LearningCurve` instead)."""

    phase: int
    skill: str
    group: str
    measure: str
    summary: Summary
    n_diverged: int


@dataclass(frozen=True)
class StudyAnalysis:
    """Everything the report, the figures and the dashboard show (JSON-able by ``asdict``);
    ``learning_curves`` is empty for a study of one trial per phase (the paper's)."""

    groups: tuple[str, ...]
    n_participants: dict[str, int]
    n_diverged: int
    phases: tuple[PhaseSummary, ...]
    baselines: tuple[Contrast, ...]
    comparisons: tuple[Contrast, ...]
    learning_curves: tuple[LearningCurve, ...] = ()


def phase_summaries(
    records: Iterable[SubmissionRecord], plan: AnalysisPlan, groups: Sequence[str]
) -> tuple[PhaseSummary, ...]:
    """Mean and sd of every measure per phase of one trial and group, with the diverged
    rollouts counted (a phase of several trials is summarised trial by trial in its learning
    curves: pooling its trials would mix the start of a training block with its end). A
    measure that does not apply to the phase's demonstration (|det Phibar| of the states an
    actions trial gives) is left out."""
    cells: dict[tuple[int, str], list[SubmissionRecord]] = {}
    for record in records:
        cells.setdefault((record.phase, record.group), []).append(record)
    out: list[PhaseSummary] = []
    for phase in range(1, len(plan.phase_skills) + 1):
        if plan.trials_of(phase) > 1:
            continue
        for group in groups:
            cell = cells.get((phase, group), [])
            diverged = sum(r.diverged for r in cell)
            applicable = applicable_measures(plan.demonstration_of(phase))
            for measure in (m for m in MEASURES if m in applicable):
                values = [getattr(r, measure) for r in cell]
                out.append(
                    PhaseSummary(
                        phase, plan.skill_of(phase), group, measure, summarise(values), diverged
                    )
                )
    return tuple(out)


def contrast(
    table: dict[str, dict[TrialKey, SubmissionRecord]],
    measure: str,
    groups: Sequence[str],
    later: int,
    earlier: int | None = None,
    *,
    name: str,
    label: str,
    skill: str,
    n_sd: float = OUTLIER_SDS,
    later_trial: int = 1,
    earlier_trial: int = 1,
) -> Contrast:
    """Compare ``measure`` at phase ``later`` (minus phase ``earlier`` if given) between groups.

    Per group the values are ``x[later] - x[earlier]`` (or ``x[later]``) of every participant
    who has the two trials (``later_trial`` of phase ``later``, ``earlier_trial`` of phase
    ``earlier``) with the measure recorded; values outside the group's ``mean +- n_sd * sd``
    are removed (:func:`outlier_mask`) before the groups are tested, ``groups[0] - groups[1]``.
    """
    later_key = (later, later_trial)
    earlier_key = None if earlier is None else (earlier, earlier_trial)
    needed = (later_key,) if earlier_key is None else (earlier_key, later_key)
    samples: list[GroupSample] = []
    kept_values: list[npt.NDArray[np.float64]] = []
    for group in groups:
        members = {pid: trials for pid, trials in table.items() if _group_of(trials) == group}
        changes: dict[str, float] = {}
        for pid, trials in members.items():
            later_value = _measured(trials, later_key, measure)
            earlier_value = 0.0 if earlier_key is None else _measured(trials, earlier_key, measure)
            if later_value is not None and earlier_value is not None:
                changes[pid] = later_value - earlier_value
        complete = {pid: members[pid] for pid in changes}
        ids = sorted(complete)
        values = np.array([changes[pid] for pid in ids], dtype=np.float64)
        mask = outlier_mask(values, n_sd)
        kept_ids = [pid for pid, out in zip(ids, mask, strict=True) if not out]
        diverged = sum(any(complete[pid][n].diverged for n in needed) for pid in kept_ids)
        samples.append(
            GroupSample(
                group=group,
                summary=summarise(values[~mask]),
                removed=tuple(
                    Outlier(pid, float(v))
                    for pid, v, out in zip(ids, values, mask, strict=True)
                    if out
                ),
                n_missing=len(members) - len(complete),
                n_diverged=diverged,
            )
        )
        kept_values.append(values[~mask])
    test = two_sample_test(kept_values[0], kept_values[1]) if len(groups) == 2 else None
    return Contrast(
        name,
        label,
        measure,
        skill,
        earlier,
        later,
        tuple(samples),
        test,
        earlier_trial=None if earlier is None else earlier_trial,
        later_trial=later_trial,
    )


def _measured(
    trials: dict[TrialKey, SubmissionRecord], key: TrialKey, measure: str
) -> float | None:
    """The participant's ``measure`` in trial ``key``; None without that trial or value."""
    record = trials.get(key)
    return None if record is None else record.measure(measure)


def _group_of(trials: dict[TrialKey, SubmissionRecord]) -> str:
    return next(iter(trials.values())).group


def compare(
    table: dict[str, dict[TrialKey, SubmissionRecord]],
    comparison: Comparison,
    measure: str,
    groups: Sequence[str],
    n_sd: float = OUTLIER_SDS,
) -> Contrast:
    """The change ``later - earlier`` of a comparison, tested between the groups."""
    return contrast(
        table,
        measure,
        groups,
        comparison.later,
        comparison.earlier,
        name=comparison.name,
        label=comparison.label,
        skill=comparison.skill,
        n_sd=n_sd,
        later_trial=comparison.later_trial,
        earlier_trial=comparison.earlier_trial,
    )


def analyse(
    records: Iterable[SubmissionRecord],
    plan: AnalysisPlan,
    groups: Sequence[str] = ("target", "control"),
    n_sd: float = OUTLIER_SDS,
) -> StudyAnalysis:
    """Run the analysis of SPEC section 5 on a table of submissions.

    Parameters
    ----------
    records : iterable of SubmissionRecord
        At most one per participant and trial.
    plan : AnalysisPlan
        The study's phases, comparisons and baseline phases (:func:`plan_from_phases`).
    groups : sequence of str
        The groups; with two, every contrast tests ``groups[0] - groups[1]``.
    n_sd : float
        The outlier rule's width in standard deviations.

    Raises
    ------
    ValueError
        When there are no records, a record's phase is not in the plan, a participant has
        two records for a trial or appears in two groups.
    """
    rows = list(records)
    if not rows:
        raise ValueError("no submissions to analyse: the study is empty")
    phases = len(plan.phase_skills)
    stray = sorted({r.phase for r in rows if r.phase > phases})
    if stray:
        raise ValueError(f"submissions for phase(s) {stray}, but the study has {phases} phases")
    table = records_by_participant(rows)
    n_participants = {g: sum(_group_of(p) == g for p in table.values()) for g in groups}
    baselines = tuple(
        contrast(
            table,
            measure,
            groups,
            phase,
            name="baseline",
            label=f"baseline: P{phase} ({plan.skill_of(phase)})",
            skill=plan.skill_of(phase),
            n_sd=n_sd,
        )
        for phase in plan.baseline_phases
        for measure in plan.baseline_measures
    )
    comparisons = tuple(
        compare(table, comparison, measure, groups, n_sd)
        for comparison in plan.comparisons
        for measure in comparison.measures
    )
    return StudyAnalysis(
        groups=tuple(groups),
        n_participants=n_participants,
        n_diverged=sum(r.diverged for r in rows),
        phases=phase_summaries(rows, plan, groups),
        baselines=baselines,
        comparisons=comparisons,
        learning_curves=learning_curves(rows, plan, groups),
    )
