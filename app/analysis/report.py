"""The analysis report: the same tables as Markdown and as a standalone HTML page.

Both renderings come from one list of :class:`Table` s, so they always agree; the HTML page
embeds nothing from the web and shows the figure from a file beside it.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from app.analysis.curves import LearningCurve
from app.analysis.records import MEASURE_LABELS, MEASURES
from app.analysis.stats import OUTLIER_SDS, Contrast, GroupSample, StudyAnalysis
from app.analysis.summary import Summary

FIGURE_NAME = "comparisons.png"
#: The learning curves' figure, written beside the report of a study with a training block.
CURVES_FIGURE_NAME = "learning_curves.png"
_MISSING = "–"
# A measure that does not apply to a phase (|det Phibar| of an actions trial).
_NOT_APPLICABLE = "n/a"


@dataclass(frozen=True)
class Table:
    """A titled table of preformatted cells, with a sentence on how to read it."""

    title: str
    note: str
    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


#: A contrast's trial keys, written only for a trial other than a phase's first (as in the
#: study file, where ``trial`` defaults to 1), so a study of one trial per phase reads as before.
_TRIAL_KEYS = ("earlier_trial", "later_trial")


def analysis_json(analysis: StudyAnalysis) -> dict[str, Any]:
    """The analysis as plain JSON types (no NaN: undefined values are ``None``);
    ``learning_curves`` only for a study with a phase of several trials."""
    data = asdict(analysis)
    for contrast in data["baselines"] + data["comparisons"]:
        for key in _TRIAL_KEYS:
            if contrast[key] in (None, 1):
                del contrast[key]
    if not data["learning_curves"]:
        del data["learning_curves"]
    return data


def compared_measures(analysis: StudyAnalysis) -> tuple[str, ...]:
    """The measures the comparisons test, in the report's order; both of :data:`MEASURES`
    for a study without comparisons (its chart shows that there are none on either)."""
    named = {c.measure for c in analysis.comparisons}
    return tuple(m for m in MEASURE_LABELS if m in named) or tuple(MEASURES)


#: Writes one value of a measure (or None, undefined) for the report.
ValueFormat = Callable[[float | None], str]


def _number(value: float | None, digits: int = 3) -> str:
    return _MISSING if value is None else f"{value:.{digits}f}"


def _significant(value: float | None, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits: plain decimals down to 1e-4, then an
    exponent, so that 0.000123 and 0.170 stand side by side and neither reads as 0.000."""
    if value is None or value == 0 or not math.isfinite(value):
        return _number(value)
    exponent = math.floor(math.log10(abs(value)))
    if exponent < -4:
        return f"{value:.{digits - 1}e}"
    return f"{value:.{max(digits - 1 - exponent, 0)}f}"


def _value_format(measure: str, decade_measures: Collection[str]) -> ValueFormat:
    """Significant digits for a measure whose values span decades, three decimals otherwise."""
    return _significant if measure in decade_measures else _number


def _mean_sd(summary: Summary, value: ValueFormat = _number) -> str:
    if summary.mean is None:
        return f"{_MISSING} (n = 0)"
    return f"{value(summary.mean)} ± {value(summary.sd)} (n = {summary.n})"


def _removed(samples: Sequence[GroupSample]) -> str:
    return ", ".join(f"{s.group} {len(s.removed)}" for s in samples)


def _t(t: float | None, df: float | None, p: float | None) -> str:
    if t is None or df is None:
        return _MISSING
    return f"t({df:.4g}) = {t:.3f}, p = {_number(p)}"


def _test_cells(contrast: Contrast, value: ValueFormat) -> tuple[str, ...]:
    """The difference and its interval in the measure's units (``value``); the test's own
    statistics, dimensionless, to three decimals."""
    test = contrast.test
    if test is None:
        return (_MISSING,) * 5
    return (
        value(test.mean_difference),
        f"[{value(test.ci_low)}, {value(test.ci_high)}]",
        _t(test.t, test.df, test.p) + (f" {test.stars}" if test.stars else ""),
        _t(test.welch_t, test.welch_df, test.welch_p),
        _number(test.cohens_d),
    )


def report_tables(
    analysis: StudyAnalysis,
    decade_measures: Collection[str] = (),
    *,
    with_learning_curves: bool = True,
) -> tuple[Table, ...]:
    """Every table of the report, in order.

    ``decade_measures`` are the measures whose values span decades on the study's robot
    (:attr:`app.teaching.Robot.decade_measures`): they are written to three significant
    digits, every other value to three decimals. The learning curves' tables
    (:func:`learning_curve_tables`) follow the per-phase table unless
    ``with_learning_curves`` is false (a page that shows them beside their charts).
    """

    def value_of(measure: str) -> ValueFormat:
        return _value_format(measure, decade_measures)

    groups = analysis.groups
    pair = " - ".join(groups[:2])
    test_headers = ("difference", "95% CI", "Student", "Welch", "Cohen's d")
    participants = Table(
        "Participants",
        f"Rollouts that left the divergence bound: {analysis.n_diverged} in all.",
        ("group", "participants"),
        tuple((g, str(analysis.n_participants[g])) for g in groups),
    )
    by_phase: dict[tuple[int, str], dict[str, Any]] = {}
    for s in analysis.phases:
        cell = by_phase.setdefault((s.phase, s.group), {"skill": s.skill, "diverged": 0})
        cell[s.measure] = s.summary
        cell["diverged"] = s.n_diverged
    phase_note = "Mean ± sd (ddof = 1) of every submission, before the outlier rule."
    if analysis.learning_curves:
        phase_note += " A phase of several trials is in its learning curve, trial by trial."
    if any(m not in cell for cell in by_phase.values() for m in MEASURES):
        phase_note += (
            f" {_NOT_APPLICABLE}: |det Phibar| scores the states a participant chose, and an"
            " actions trial's states are the study's."
        )
    phases = Table(
        "Per phase and group",
        phase_note,
        ("phase", "skill", "group", *MEASURES.values(), "diverged"),
        tuple(
            (
                f"P{phase}",
                c["skill"],
                group,
                *(_mean_sd(c[m], value_of(m)) if m in c else _NOT_APPLICABLE for m in MEASURES),
                str(c["diverged"]),
            )
            for (phase, group), c in by_phase.items()
        ),
    )
    baselines = Table(
        "Baseline check",
        f"Levels of the phases before any guidance, {pair}: they should not differ.",
        ("phase", "measure", *groups, *test_headers, "removed"),
        tuple(
            (
                f"P{b.later} ({b.skill})",
                MEASURE_LABELS[b.measure],
                *(_mean_sd(s.summary, value_of(b.measure)) for s in b.samples),
                *_test_cells(b, value_of(b.measure)),
                _removed(b.samples),
            )
            for b in analysis.baselines
        ),
    )
    comparisons = Table(
        "Comparisons",
        f"Change later - earlier per participant, {pair}; two-tailed t-tests; "
        "* p < 0.05, ** p < 0.01 (Student).",
        (
            "comparison",
            "measure",
            *groups,
            *test_headers,
            "removed",
            "missing a phase",
            "diverged (kept)",
        ),
        tuple(
            (
                c.label,
                MEASURE_LABELS[c.measure],
                *(_mean_sd(s.summary, value_of(c.measure)) for s in c.samples),
                *_test_cells(c, value_of(c.measure)),
                _removed(c.samples),
                ", ".join(f"{s.group} {s.n_missing}" for s in c.samples),
                ", ".join(f"{s.group} {s.n_diverged}" for s in c.samples),
            )
            for c in analysis.comparisons
        ),
    )
    outliers = Table(
        "Removed as outliers",
        f"Values outside mean ± {OUTLIER_SDS:g} sd of their group, removed before the test.",
        ("contrast", "measure", "group", "participant", "value"),
        tuple(
            (c.label, MEASURE_LABELS[c.measure], s.group, o.participant_id, f"{o.value:.6g}")
            for c in analysis.baselines + analysis.comparisons
            for s in c.samples
            for o in s.removed
        ),
    )
    curves = learning_curve_tables(analysis, decade_measures) if with_learning_curves else ()
    return participants, phases, *(c.table for c in curves), baselines, comparisons, outliers


@dataclass(frozen=True)
class PhaseCurves:
    """The learning curves of one phase as a table, and which measures it holds."""

    phase: int
    measures: tuple[str, ...]
    table: Table


def learning_curve_tables(
    analysis: StudyAnalysis, decade_measures: Collection[str] = ()
) -> tuple[PhaseCurves, ...]:
    """A table per phase of several trials: each measure by trial, mean ± sd per group
    (:mod:`app.analysis.curves`); none for a study of one trial per phase."""
    by_phase: dict[int, list[LearningCurve]] = {}
    for curve in analysis.learning_curves:
        by_phase.setdefault(curve.phase, []).append(curve)
    return tuple(
        PhaseCurves(
            phase,
            tuple(curve.measure for curve in curves),
            Table(
                f"Learning curve: P{phase} ({curves[0].skill})",
                f"Mean ± sd (ddof = 1) of every submission of each of the phase's "
                f"{curves[0].trials} trials, before the outlier rule; diverged rollouts per "
                "group.",
                ("measure", "trial", *analysis.groups, "diverged"),
                tuple(
                    _curve_row(
                        curve, trial, analysis.groups, _value_format(curve.measure, decade_measures)
                    )
                    for curve in curves
                    for trial in range(1, curve.trials + 1)
                ),
            ),
        )
        for phase, curves in by_phase.items()
    )


def _curve_row(
    curve: LearningCurve, trial: int, groups: Sequence[str], value: ValueFormat
) -> tuple[str, ...]:
    points = [p for p in curve.points if p.trial == trial]
    by_group = {p.group: p for p in points}
    return (
        MEASURE_LABELS[curve.measure],
        str(trial),
        *(_mean_sd(by_group[g].summary, value) for g in groups),
        ", ".join(f"{g} {by_group[g].n_diverged}" for g in groups),
    )


_FIGURE_ALT = "Change per comparison and group, mean ± sd"
_CURVES_ALT = "Each measure by trial of every phase of several trials, mean ± sd per group"


def render_markdown(
    analysis: StudyAnalysis,
    figure: str | None = FIGURE_NAME,
    decade_measures: Collection[str] = (),
    curves_figure: str | None = None,
) -> str:
    """The report as Markdown; ``figure`` and ``curves_figure`` are the PNGs' paths relative
    to the report, if any; ``decade_measures`` as in :func:`report_tables`."""
    lines = ["# Analysis of the human study", ""]
    if figure is not None:
        lines += [f"![{_FIGURE_ALT}]({figure})", ""]
    if curves_figure is not None:
        lines += [f"![{_CURVES_ALT}]({curves_figure})", ""]
    for table in report_tables(analysis, decade_measures):
        lines += [f"## {table.title}", "", table.note, ""]
        if not table.rows:
            lines += ["None.", ""]
            continue
        lines.append("| " + " | ".join(table.headers) + " |")
        lines.append("|" + " --- |" * len(table.headers))
        lines += [
            "| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in table.rows
        ]
        lines.append("")
    return "\n".join(lines)


_STYLE = (
    "body{font-family:system-ui,sans-serif;margin:2rem;max-width:80rem}"
    "table{border-collapse:collapse;margin-bottom:1.5rem}"
    "th,td{border:1px solid #ccc;padding:.25rem .5rem;text-align:left;font-size:.9rem}"
    "th{background:#f0f0f0}img{max-width:100%}"
)


def render_html(
    analysis: StudyAnalysis,
    figure: str | None = FIGURE_NAME,
    decade_measures: Collection[str] = (),
    curves_figure: str | None = None,
) -> str:
    """The report as a standalone HTML page; every cell is escaped; the arguments as in
    :func:`render_markdown`."""
    parts = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>Analysis of the human study</title>",
        f"<style>{_STYLE}</style></head><body>",
        "<h1>Analysis of the human study</h1>",
    ]
    for source, alt in ((figure, _FIGURE_ALT), (curves_figure, _CURVES_ALT)):
        if source is not None:
            parts.append(f'<img src="{html.escape(source)}" alt="{alt}">')
    for table in report_tables(analysis, decade_measures):
        parts += [f"<h2>{html.escape(table.title)}</h2>", f"<p>{html.escape(table.note)}</p>"]
        if not table.rows:
            parts.append("<p>None.</p>")
            continue
        head = "".join(f"<th>{html.escape(h)}</th>" for h in table.headers)
        body = "".join(
            "<tr>" + "".join(f"<td>{html.escape(cell)}</td>" for cell in row) + "</tr>"
            for row in table.rows
        )
        parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(
    analysis: StudyAnalysis, out_dir: Path, decade_measures: Collection[str] = ()
) -> list[Path]:
    """Write ``report.md``, ``report.html``, ``analysis.json`` and the figures into ``out_dir``.

    The comparisons' figure is left out when the study has no comparisons, the learning
    curves' when it has no phase of several trials; ``decade_measures`` as in
    :func:`report_tables` (``analysis.json`` keeps every value exact). Returns the written
    paths.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    figure: str | None = None
    curves_figure: str | None = None
    # Imported only to draw: matplotlib is slow to import and the web app renders reports
    # without it.
    if analysis.comparisons:
        from app.analysis.figures import comparison_figure_png

        path = out_dir / FIGURE_NAME
        path.write_bytes(comparison_figure_png(analysis))
        written.append(path)
        figure = FIGURE_NAME
    if analysis.learning_curves:
        from app.analysis.figures import learning_curve_figure_png

        path = out_dir / CURVES_FIGURE_NAME
        path.write_bytes(learning_curve_figure_png(analysis))
        written.append(path)
        curves_figure = CURVES_FIGURE_NAME
    for name, text in (
        ("report.md", render_markdown(analysis, figure, decade_measures, curves_figure)),
        ("report.html", render_html(analysis, figure, decade_measures, curves_figure)),
        ("analysis.json", json.dumps(analysis_json(analysis), indent=2, allow_nan=False)),
    ):
        path = out_dir / name
        path.write_text(text + "\n", encoding="utf-8")
        written.append(path)
    return written
