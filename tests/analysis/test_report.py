"""The report and the figure show the analysis's numbers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.image import imread

from app.analysis import SubmissionRecord, analyse, plan_from_phases
from app.analysis.figures import comparison_figure
from app.analysis.report import render_html, render_markdown, write_report

PLAN = plan_from_phases(["S1", "S2", "S1", "S2", "S1", "S2"], guided_phases={3})


def _records() -> list[SubmissionRecord]:
    """Twelve per group; the target group's |det Phibar| rises by about 0.5 from P1 to P3."""
    rng = np.random.default_rng(5)
    records = []
    for group, gain in (("target", 0.5), ("control", 0.0)):
        for i in range(12):
            pid = f"<{group}{i}>"  # markup in an id must not reach the HTML unescaped
            for phase in range(1, 7):
                det = 0.2 + (gain if phase == 3 else 0.0) + rng.normal(0, 0.05)
                records.append(SubmissionRecord(pid, group, phase, det, 1 + rng.random(), False))
    return records


def test_markdown_reports_each_comparison_with_its_test() -> None:
    analysis = analyse(_records(), PLAN)
    text = render_markdown(analysis)
    guidance = next(c for c in analysis.comparisons if c.measure == "abs_det_phibar")
    assert guidance.test.stars == "**"
    row = next(line for line in text.splitlines() if line.startswith("| guidance"))
    assert f"t(22) = {guidance.test.t:.3f}, p = {guidance.test.p:.3f} **" in row
    for comparison in PLAN.comparisons:
        assert comparison.label in text
    assert "![Change per comparison and group, mean ± sd](comparisons.png)" in text


def test_html_escapes_cells() -> None:
    records = _records()
    records.append(SubmissionRecord("<script>", "target", 1, 50.0, 1.0, False))
    html = render_html(analyse(records, PLAN))
    assert "<script>" not in html
    assert "&lt;script&gt;" in html


def test_figure_marks_the_significant_difference_with_stars() -> None:
    analysis = analyse(_records(), PLAN)
    figure = comparison_figure(analysis)
    axes = figure.axes
    assert len(axes) == 2 * len(PLAN.comparisons)
    guidance_det = axes[0]
    assert [t.get_text() for t in guidance_det.texts] == ["**"]
    heights = [bar.get_height() for bar in guidance_det.patches]
    expected = [s.summary.mean for s in analysis.comparisons[0].samples]
    np.testing.assert_allclose(heights, expected)


def test_write_report_writes_the_page_the_figure_and_json(tmp_path: Path) -> None:
    analysis = analyse(_records(), PLAN)
    written = write_report(analysis, tmp_path / "out")
    assert sorted(p.name for p in written) == [
        "analysis.json",
        "comparisons.png",
        "report.html",
        "report.md",
    ]
    image = imread(tmp_path / "out" / "comparisons.png")
    assert image.ndim == 3 and image.shape[0] > 100
    data = json.loads((tmp_path / "out" / "analysis.json").read_text())
    assert data["comparisons"][0]["name"] == "guidance"
    assert data["comparisons"][0]["test"]["stars"] == "**"


def test_study_without_guidance_has_a_report_but_no_figure(tmp_path: Path) -> None:
    plan = plan_from_phases(["S1", "S2", "S1", "S2", "S1", "S2"], guided_phases=set())
    written = write_report(analyse(_records(), plan), tmp_path)
    assert "comparisons.png" not in {p.name for p in written}
    assert "![" not in (tmp_path / "report.md").read_text()
