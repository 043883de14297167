"""The analysis, report, figure and ``teachlab analyse`` follow the study file's comparisons."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from app.analysis import (
    AnalysisPlan,
    Comparison,
    SubmissionRecord,
    analyse,
    parse_submissions_csv,
    plan_from_design,
)
from app.analysis.figures import comparison_figure
from app.analysis.report import analysis_json, render_markdown
from app.cli import main
from app.design import parse_design

PAPER_FILE = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"
# The follow-up's kind of comparisons: P5 against P1 on E_l2, P6 against P2 on E_RMSE.
COMPARISONS = """
[[comparisons]]
name = "retention"
measure = "e_l2"
earlier = {phase = 1}
later = {phase = 5}

[[comparisons]]
name = "generalisation"
measure = ["e_rmse", "e_l2"]
earlier = {phase = 2}
later = {phase = 6}
"""


def _design_text() -> str:
    return PAPER_FILE.read_text(encoding="utf-8") + COMPARISONS


def _records(with_e_l2: bool = True) -> list[SubmissionRecord]:
    """Ten per group over six phases; the target group's E_l2 falls by 1 from P1 to P5."""
    rng = np.random.default_rng(11)
    records = []
    for group, gain in (("target", 1.0), ("control", 0.0)):
        for i in range(10):
            for phase in range(1, 7):
                e_l2 = 3.0 - (gain if phase == 5 else 0.0) + rng.normal(0, 0.1)
                records.append(
                    SubmissionRecord(
                        f"{group}{i}",
                        group,
                        phase,
                        float(rng.random()),
                        float(1 + rng.random()),
                        False,
                        e_l2=e_l2 if with_e_l2 else None,
                    )
                )
    return records


def test_the_plan_is_the_files_comparisons_with_their_measures() -> None:
    plan = plan_from_design(parse_design(_design_text()))
    assert plan.comparisons == (
        Comparison("retention", "S1", 1, 5, measures=("e_l2",)),
        Comparison("generalisation", "S2", 2, 6, measures=("e_rmse", "e_l2")),
    )
    # The baseline check (the phases before guidance) covers the measures compared.
    assert plan.baseline_phases == (1, 2)
    assert plan.baseline_measures == ("e_rmse", "e_l2")


def test_the_analysis_tests_each_comparison_on_its_own_measures() -> None:
    analysis = analyse(_records(), plan_from_design(parse_design(_design_text())))
    assert [(c.name, c.measure) for c in analysis.comparisons] == [
        ("retention", "e_l2"),
        ("generalisation", "e_rmse"),
        ("generalisation", "e_l2"),
    ]
    retention = analysis.comparisons[0]
    target, control = (s.summary for s in retention.samples)
    assert target.mean == pytest.approx(-1.0, abs=0.15)
    assert control.mean == pytest.approx(0.0, abs=0.15)
    assert retention.test is not None and retention.test.df == 18 and retention.test.stars == "**"
    assert {(b.later, b.measure) for b in analysis.baselines} == {
        (1, "e_rmse"),
        (1, "e_l2"),
        (2, "e_rmse"),
        (2, "e_l2"),
    }
    text = render_markdown(analysis)
    assert "| retention: P1 -> P5 (S1) | E_l2 |" in text
    assert "| |det Phibar| |" not in text.split("## Comparisons")[1].split("## Removed")[0]


def test_a_participant_without_the_measure_counts_as_missing() -> None:
    analysis = analyse(_records(with_e_l2=False), plan_from_design(parse_design(_design_text())))
    retention = analysis.comparisons[0]
    assert [s.n_missing for s in retention.samples] == [10, 10]
    assert retention.test is None


def test_a_comparison_takes_the_trials_it_names_and_the_json_writes_trials_not_1() -> None:
    """Trials beyond the first (a training block) are compared as the plan names them."""
    plan = AnalysisPlan(
        ("S1", "S1"),
        (Comparison("training", "S1", 1, 2, measures=("e_rmse",), later_trial=3),),
        baseline_phases=(1,),
        baseline_measures=("e_rmse",),
    )
    records = []
    for group, gain in (("target", 2.0), ("control", 0.0)):
        for i in range(4):
            pid = f"{group}{i}"
            records.append(SubmissionRecord(pid, group, 1, 0.5, 5.0 + i, False))
            for trial in (1, 2, 3):
                value = 5.0 + i - (gain if trial == 3 else 0.0)
                records.append(SubmissionRecord(pid, group, 2, 0.5, value, False, trial=trial))
    analysis = analyse(records, plan)
    (training,) = analysis.comparisons
    assert training.label == "training: P1 -> P2 trial 3 (S1)"
    assert [s.summary.mean for s in training.samples] == [-2.0, 0.0]
    data = analysis_json(analysis)
    assert data["comparisons"][0]["later_trial"] == 3
    assert "earlier_trial" not in data["comparisons"][0]
    assert "earlier_trial" not in data["baselines"][0] and "later_trial" not in data["baselines"][0]


def test_the_figure_has_a_column_per_measure_compared_and_leaves_untested_cells_empty() -> None:
    analysis = analyse(_records(), plan_from_design(parse_design(_design_text())))
    figure = comparison_figure(analysis)
    axes = figure.axes
    assert len(axes) == 4  # two comparisons x (E_RMSE, E_l2)
    retention_e_rmse, retention_e_l2, generalisation_e_rmse, _ = axes
    assert not retention_e_rmse.axison
    assert retention_e_l2.get_ylabel() == "Change in $E_{l2}$"
    assert generalisation_e_rmse.get_ylabel() == "Change in $E_{RMSE}$"


def test_a_csv_gives_the_analysis_its_e_l2_and_trial_columns() -> None:
    table = (
        "participant_id,group,phase,trial,abs_det_phibar,e_rmse,e_l2,diverged\n"
        "7,target,3,2,0.25,1.5,0.75,false\n"
    )
    (record,) = parse_submissions_csv(io.StringIO(table))
    assert (record.trial, record.e_l2, record.action_error) == (2, 0.75, None)


def test_teachlab_analyse_follows_the_study_files_comparisons(tmp_path: Path, capsys) -> None:
    study = tmp_path / "study.toml"
    study.write_text(_design_text())
    lines = ["participant_id,group,phase,abs_det_phibar,e_rmse,e_l2,diverged"]
    lines += [
        f"{r.participant_id},{r.group},{r.phase},{r.abs_det_phibar},{r.e_rmse},{r.e_l2},false"
        for r in _records()
    ]
    source = tmp_path / "submissions.csv"
    source.write_text("\n".join(lines) + "\n")
    out = tmp_path / "report"
    arguments = ["analyse", "--csv", str(source), "--out", str(out), "--study", str(study)]
    assert main(arguments) == 0
    capsys.readouterr()
    data = json.loads((out / "analysis.json").read_text())
    assert [(c["label"], c["measure"]) for c in data["comparisons"]] == [
        ("retention: P1 -> P5 (S1)", "e_l2"),
        ("generalisation: P2 -> P6 (S2)", "e_rmse"),
        ("generalisation: P2 -> P6 (S2)", "e_l2"),
    ]
