"""The report of an arm study (studies/arm.toml) shows its |det Phibar| readably: the arm's
values span 1e-4 to 0.17, so three decimals would print most of them as 0.000."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import numpy as np
import pytest

from app.analysis import StudyAnalysis, analyse, plan_from_design
from app.analysis.report import report_tables, write_report
from app.bots.local import LocalSubmission, evaluate_submissions, slider_box
from app.design import load_design

ARM = load_design(Path(__file__).resolve().parents[2] / "studies" / "arm.toml")
DECADES = ARM.robot_model.decade_measures
_NUMBER = re.compile(r"-?\d+\.\d+(?:e[-+]\d+)?")


@pytest.fixture(scope="module")
def arm_analysis() -> StudyAnalysis:
    """Ten participants who place the arm's N = 5 via points at random in its workspace (as
    the random bot does), with the study's noise; evaluated as the server evaluates them."""
    rng = np.random.default_rng(11)
    box = slider_box(ARM)
    submissions = [
        LocalSubmission(
            f"bot-{i}",
            ARM.groups[i % 2],
            phase,
            ARM.phase(phase).skill,
            box.uniform(rng, 5),
            rng.normal(0.0, 0.1, (5, 2)),
        )
        for i in range(10)
        for phase in range(1, ARM.phases_total + 1)
    ]
    records = evaluate_submissions(submissions, ARM.v_max, design=ARM)
    return analyse(records, plan_from_design(ARM), ARM.groups)


def _printed(cell: str) -> list[float]:
    return [float(number) for number in _NUMBER.findall(cell)]


def _assert_readable(cell: str, exact: list[float | None], measure: str) -> None:
    """Every non-zero value in ``cell`` prints as non-zero; a decade measure's to 3 digits."""
    shown = _printed(cell)
    values = [v for v in exact if v is not None]
    assert len(shown) >= len(values), cell
    for printed, value in zip(shown, values, strict=False):
        if value != 0:
            assert printed != 0, f"{measure} {value!r} prints as {cell!r}"
        if measure in DECADES:
            assert printed == pytest.approx(value, rel=5e-3), cell


def test_the_arm_decides_that_its_index_spans_decades() -> None:
    assert DECADES == ("abs_det_phibar",)


def test_no_measure_of_the_arm_study_prints_as_zero(arm_analysis: StudyAnalysis) -> None:
    _, phases, baselines, comparisons, _ = report_tables(arm_analysis, DECADES)
    shown = [
        value
        for c in arm_analysis.baselines + arm_analysis.comparisons
        if c.measure == "abs_det_phibar" and c.test is not None
        for value in (c.test.mean_difference, c.test.ci_low, c.test.ci_high)
    ]
    assert any(0 < abs(v) < 5e-4 for v in shown if v is not None)  # 0.000 at three decimals
    by_cell = {(f"P{s.phase}", s.group, s.measure): s.summary for s in arm_analysis.phases}
    measure_columns = (
        list(phases.headers).index("|det Phibar|"),
        list(phases.headers).index("E_RMSE"),
    )
    for row in phases.rows:
        for column, measure in zip(measure_columns, ("abs_det_phibar", "e_rmse"), strict=True):
            summary = by_cell[(row[0], row[2], measure)]
            _assert_readable(row[column].split("(n =")[0], [summary.mean, summary.sd], measure)
    for table, contrasts in (
        (baselines, arm_analysis.baselines),
        (comparisons, arm_analysis.comparisons),
    ):
        assert len(table.rows) == len(contrasts) > 0
        for row, contrast in zip(table.rows, contrasts, strict=True):
            first = 2
            for offset, sample in enumerate(contrast.samples):
                summary = sample.summary
                cell = row[first + offset].split("(n =")[0]
                _assert_readable(cell, [summary.mean, summary.sd], contrast.measure)
            test = contrast.test
            assert test is not None
            difference, interval = row[first + 2], row[first + 3]
            _assert_readable(difference, [test.mean_difference], contrast.measure)
            _assert_readable(interval, [test.ci_low, test.ci_high], contrast.measure)


def test_the_arm_reports_json_stays_exact(arm_analysis: StudyAnalysis, tmp_path: Path) -> None:
    write_report(arm_analysis, tmp_path, DECADES)
    data = json.loads((tmp_path / "analysis.json").read_text())
    exact = [s.summary.mean for s in arm_analysis.phases]
    assert [s["summary"]["mean"] for s in data["phases"]] == exact
    markdown = (tmp_path / "report.md").read_text()
    page = (tmp_path / "report.html").read_text()
    for table in report_tables(arm_analysis, DECADES):
        for row in table.rows:
            assert "| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" in markdown
            assert "".join(f"<td>{html.escape(c)}</td>" for c in row) in page
