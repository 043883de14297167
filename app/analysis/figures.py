"""The paper's figure "Difference in teaching quality and learning error", and the learning
curves of a study's training blocks.

The paper's figure: one row per comparison, one column per measure the comparisons name:
bars of each group's mean change with error bars of +- 1 sd, and a bracket with ``*``
(p < 0.05) or ``**`` (p < 0.01) over a significant difference, as in the paper. The learning
curves: one row per phase of several trials, one column per measure drawn for it, each
group's mean by trial as a line with a band of +- 1 sd. Drawn with matplotlib's Agg backend,
so it needs no display.
"""

from __future__ import annotations

import io
import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.analysis.curves import LearningCurve
from app.analysis.records import MEASURE_LABELS
from app.analysis.report import compared_measures
from app.analysis.stats import Contrast, StudyAnalysis

_BAR_COLOUR = "0.7"
_LABELS = {
    "abs_det_phibar": "Change in |det $\\bar{\\Phi}$|",
    "e_rmse": "Change in $E_{RMSE}$",
    "e_l2": "Change in $E_{l2}$",
    "action_error": "Change in action error",
}
_CURVE_LABELS = {
    "abs_det_phibar": "|det $\\bar{\\Phi}$|",
    "e_rmse": "$E_{RMSE}$",
    "e_l2": "$E_{l2}$",
    "action_error": "Action error",
}
#: Each group's line: a dark solid one, then lighter dashed and dotted ones, so that the
#: groups differ in print and to readers who do not tell colours apart.
_GROUP_STYLES: tuple[tuple[str, str, str], ...] = (
    ("0.1", "-", "o"),
    ("0.5", "--", "s"),
    ("0.3", ":", "^"),
    ("0.65", "-.", "D"),
)


def comparison_figure(analysis: StudyAnalysis) -> Figure:
    """The figure of every comparison in ``analysis`` (rows) and measure (columns).

    Raises
    ------
    ValueError
        When the analysis has no comparisons (a study without guidance).
    """
    names = list(dict.fromkeys(c.label for c in analysis.comparisons))
    if not names:
        raise ValueError("the study has no comparisons to plot")
    measures = compared_measures(analysis)
    figure = Figure(figsize=(4.0 * len(measures), 2.8 * len(names)), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(names), len(measures), squeeze=False)
    for row, name in enumerate(names):
        for column, measure in enumerate(measures):
            contrast = next(
                (c for c in analysis.comparisons if c.label == name and c.measure == measure),
                None,
            )
            if contrast is None:  # this comparison is not tested on this measure
                axes[row][column].set_axis_off()
            else:
                _draw_bars(axes[row][column], contrast)
    return figure


def comparison_figure_png(analysis: StudyAnalysis, dpi: int = 120) -> bytes:
    """:func:`comparison_figure` as PNG bytes."""
    buffer = io.BytesIO()
    comparison_figure(analysis).savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _draw_bars(ax: Axes, contrast: Contrast) -> None:
    groups = [sample.group.capitalize() for sample in contrast.samples]
    means = [sample.summary.mean or 0.0 for sample in contrast.samples]
    sds = [sample.summary.sd or 0.0 for sample in contrast.samples]
    positions = range(len(groups))
    ax.bar(positions, means, yerr=sds, color=_BAR_COLOUR, capsize=4, width=0.6)
    ax.axhline(0.0, color="0.3", linewidth=0.8)
    ax.set_xticks(list(positions), groups)
    ax.set_ylabel(_LABELS[contrast.measure])
    test = contrast.test
    details = [f"n={sample.summary.n}" for sample in contrast.samples]
    if test is not None and test.t is not None and test.p is not None:
        details.append(f"t({test.df:g}) = {test.t:.3f}, p = {test.p:.3f}")
    ax.set_title(f"{contrast.label}\n{', '.join(details)}", fontsize=9)
    if test is not None and test.stars:
        tops = [m + s for m, s in zip(means, sds, strict=True)]
        span = max(tops) - min(min(m - s for m, s in zip(means, sds, strict=True)), 0.0)
        height = max(tops) + 0.08 * (span or 1.0)
        tick = 0.03 * (span or 1.0)
        ax.plot([0, 0, 1, 1], [height - tick, height, height, height - tick], color="black")
        ax.text(0.5, height, test.stars, ha="center", va="bottom")
        ax.set_ylim(top=height + 4 * tick)


def learning_curve_figure(analysis: StudyAnalysis) -> Figure:
    """The learning curves of ``analysis``: a row per phase of several trials, a column per
    measure (its cell left empty where the phase has no curve of that measure).

    Raises
    ------
    ValueError
        When the analysis has no learning curves (no phase of several trials).
    """
    curves = analysis.learning_curves
    if not curves:
        raise ValueError("the study has no phase of several trials to draw")
    phases = list(dict.fromkeys(curve.phase for curve in curves))
    drawn = {curve.measure for curve in curves}
    measures = [measure for measure in MEASURE_LABELS if measure in drawn]
    figure = Figure(figsize=(4.0 * len(measures), 3.0 * len(phases)), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(phases), len(measures), squeeze=False)
    for row, phase in enumerate(phases):
        for column, measure in enumerate(measures):
            curve = next((c for c in curves if c.phase == phase and c.measure == measure), None)
            if curve is None:
                axes[row][column].set_axis_off()
            else:
                _draw_curve(axes[row][column], curve, analysis.groups)
    return figure


def learning_curve_figure_png(analysis: StudyAnalysis, dpi: int = 120) -> bytes:
    """:func:`learning_curve_figure` as PNG bytes."""
    buffer = io.BytesIO()
    learning_curve_figure(analysis).savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _draw_curve(ax: Axes, curve: LearningCurve, groups: tuple[str, ...]) -> None:
    for index, group in enumerate(groups):
        colour, line, marker = _GROUP_STYLES[index % len(_GROUP_STYLES)]
        points = curve.of_group(group)
        # NaN where the group has no value in a trial (nobody there yet): a gap in the line.
        means = np.array([_or_nan(p.summary.mean) for p in points])
        sds = np.array([p.summary.sd or 0.0 for p in points])
        trials = [p.trial for p in points]
        ax.plot(
            trials, means, color=colour, linestyle=line, marker=marker, label=group.capitalize()
        )
        ax.fill_between(trials, means - sds, means + sds, color=colour, alpha=0.15, linewidth=0)
    ax.set_xticks(range(1, curve.trials + 1))
    ax.set_xlabel("Trial")
    ax.set_ylabel(_CURVE_LABELS[curve.measure])
    ax.set_title(f"P{curve.phase} ({curve.skill}), mean ± sd", fontsize=9)
    ax.legend(fontsize=8)


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else value
