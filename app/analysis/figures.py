"""The paper's figure "Difference in teaching quality and learning error".

One row per comparison, one column per measure the comparisons name: bars of each group's
mean change with error bars of +- 1 sd, and a bracket with ``*`` (p < 0.05) or ``**``
(p < 0.01) over a significant difference, as in the paper. Drawn with matplotlib's Agg
backend, so it needs no display.
"""

from __future__ import annotations

import io

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.analysis.report import compared_measures
from app.analysis.stats import Contrast, StudyAnalysis

_BAR_COLOUR = "0.7"
_LABELS = {
    "abs_det_phibar": "Change in |det $\\bar{\\Phi}$|",
    "e_rmse": "Change in $E_{RMSE}$",
    "e_l2": "Change in $E_{l2}$",
    "action_error": "Change in action error",
}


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
