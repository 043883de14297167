"""A phase of several trials: its learning curves (mean and sd per group by trial), the
comparisons naming its trials, the report, the figure, ``teachlab analyse`` and ``power``.

The curves' numbers are checked against means and sds worked out by hand; the paper's study
(one trial per phase) must come out as it did before curves existed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from app.analysis import (
    AnalysisPlan,
    SubmissionRecord,
    analyse,
    plan_from_design,
    plan_from_phases,
)
from app.analysis.figures import learning_curve_figure
from app.analysis.records import read_submissions_csv
from app.analysis.report import analysis_json, render_markdown, report_tables
from app.bots.pilot import PilotData
from app.bots.power import contrast_powers
from app.bots.report import PilotDescription, write_pilot_report
from app.cli import main
from app.design import parse_design

TRIALS_FILE = Path(__file__).resolve().parents[1] / "trials_study.toml"
# P1 one trial, P2 three trials (S1), P3 one trial; the file compares P1 -> P2 trial 3. Here
# also the block's first trial against its last, within the phase.
WITHIN_BLOCK = """
[[comparisons]]
name = "within_block"
measure = "e_rmse"
earlier = {phase = 2, trial = 1}
later = {phase = 2, trial = 3}
"""
PLAN = plan_from_design(parse_design(TRIALS_FILE.read_text(encoding="utf-8") + WITHIN_BLOCK))

# E_RMSE of P2 by participant, trials 1, 2, 3 (None: that trial not submitted yet).
P2_E_RMSE = {
    "t0": (1.0, 0.5, 0.25),
    "t1": (2.0, 1.0, 0.75),
    "t2": (4.0, 2.5, None),
    "c0": (3.0, 3.0, 2.0),
    "c1": (5.0, 4.0, 4.0),
}


def _block_records() -> list[SubmissionRecord]:
    """Five participants; t0 has no E_l2 in trial 2 (an older row), t2 stopped after trial 2."""
    records = []
    for pid, values in P2_E_RMSE.items():
        group = "target" if pid.startswith("t") else "control"
        records.append(SubmissionRecord(pid, group, 1, 0.3, 6.0, False, e_l2=1.0))
        for trial, e_rmse in enumerate(values, start=1):
            if e_rmse is None:
                continue
            e_l2 = None if (pid, trial) == ("t0", 2) else e_rmse / 2
            det = 0.1 * trial
            records.append(
                SubmissionRecord(pid, group, 2, det, e_rmse, pid == "c1", trial=trial, e_l2=e_l2)
            )
    return records


def _curve(analysis, phase: int, measure: str):
    return next(c for c in analysis.learning_curves if (c.phase, c.measure) == (phase, measure))


def test_the_plan_knows_the_phases_trials_and_the_papers_plan_is_unchanged() -> None:
    assert PLAN.phase_trials == (1, 3, 1)
    assert PLAN.multi_trial_phases == (2,)
    paper = plan_from_phases(["S1", "S2", "S1", "S2", "S1", "S2"], guided_phases={3})
    assert (paper.phase_trials, paper.phase_demonstrations, paper.multi_trial_phases) == (
        (),
        (),
        (),
    )
    written_out = AnalysisPlan(
        paper.phase_skills,
        paper.comparisons,
        paper.baseline_phases,
        phase_trials=(1,) * 6,
        phase_demonstrations=("states",) * 6,
    )
    assert written_out == paper


def test_each_trial_has_the_mean_and_sd_of_its_groups_values_by_hand() -> None:
    analysis = analyse(_block_records(), PLAN)
    assert [c.measure for c in analysis.learning_curves] == ["abs_det_phibar", "e_rmse", "e_l2"]
    e_rmse = _curve(analysis, 2, "e_rmse")
    assert (e_rmse.phase, e_rmse.skill, e_rmse.trials) == (2, "S1", 3)
    assert [(p.trial, p.group) for p in e_rmse.points] == [
        (trial, group) for trial in (1, 2, 3) for group in ("target", "control")
    ]
    target = e_rmse.of_group("target")
    # Trial 1: 1, 2, 4: mean 7/3, sd sqrt(((4/3)^2 + (1/3)^2 + (5/3)^2) / 2) = sqrt(7/3).
    assert target[0].summary.n == 3
    assert target[0].summary.mean == pytest.approx(7 / 3)
    assert target[0].summary.sd == pytest.approx(math.sqrt(7 / 3))
    # Trial 3: t2 has not got there: 0.25 and 0.75, mean 0.5, sd 0.25 sqrt 2.
    assert (target[2].summary.n, target[2].summary.mean) == (2, 0.5)
    assert target[2].summary.sd == pytest.approx(0.25 * math.sqrt(2))
    control = e_rmse.of_group("control")
    # Trial 2: 3 and 4: mean 3.5, sd sqrt(0.5); c1's rollouts are all diverged.
    assert (control[1].summary.mean, control[1].n_diverged) == (3.5, 1)
    assert control[1].summary.sd == pytest.approx(math.sqrt(0.5))
    # A record without the measure is left out of that curve only: t0's trial 2 has no E_l2.
    e_l2 = _curve(analysis, 2, "e_l2").of_group("target")
    assert (e_l2[1].summary.n, e_l2[1].summary.mean) == (2, pytest.approx((1.0 + 2.5) / 4))
    assert e_rmse.of_group("target")[1].summary.n == 3
    # |det Phibar| is 0.1 per trial for everyone: sd 0 in a group of several.
    det = _curve(analysis, 2, "abs_det_phibar").of_group("control")
    assert [(p.summary.mean, p.summary.sd) for p in det] == [
        (pytest.approx(0.1), 0.0),
        (pytest.approx(0.2), 0.0),
        (pytest.approx(0.3), 0.0),
    ]


def test_the_phase_table_leaves_the_block_to_its_curve_instead_of_pooling_its_trials() -> None:
    analysis = analyse(_block_records(), PLAN)
    assert {s.phase for s in analysis.phases} == {1, 3}


def test_comparisons_naming_trials_use_the_outlier_rule_and_the_tests_of_spec_5() -> None:
    """P2 trial 1 -> trial 3 within the block, with one change beyond 3 sd of its group."""
    rng = np.random.default_rng(4)
    changes = {"target": rng.normal(-1.0, 0.2, 12), "control": rng.normal(0.0, 0.2, 12)}
    changes["control"][0] = 40.0  # beyond mean + 3 sd of the other eleven and itself
    records = []
    for group, values in changes.items():
        for i, change in enumerate(values):
            pid = f"{group}{i}"
            start = 5.0 + rng.random()
            records.append(SubmissionRecord(pid, group, 1, 0.3, start, False))
            records.append(SubmissionRecord(pid, group, 2, 0.3, start, False, trial=1))
            records.append(SubmissionRecord(pid, group, 2, 0.3, start + 0.5, False, trial=2))
            records.append(
                SubmissionRecord(pid, group, 2, 0.3, start + float(change), False, trial=3)
            )
    analysis = analyse(records, PLAN)
    within = next(c for c in analysis.comparisons if c.name == "within_block")
    assert within.label == "within_block: P2 -> P2 trial 3 (S1)"
    assert (within.earlier, within.earlier_trial, within.later, within.later_trial) == (2, 1, 2, 3)
    target, control = within.samples
    assert [o.participant_id for o in control.removed] == ["control0"]
    kept_target, kept_control = changes["target"], changes["control"][1:]
    assert control.summary.mean == pytest.approx(kept_control.mean())
    assert target.summary.sd == pytest.approx(kept_target.std(ddof=1))
    student = stats.ttest_ind(kept_target, kept_control)
    welch = stats.ttest_ind(kept_target, kept_control, equal_var=False)
    assert within.test is not None
    assert within.test.df == 12 + 11 - 2
    assert within.test.t == pytest.approx(student.statistic)
    assert within.test.p == pytest.approx(student.pvalue)
    assert within.test.welch_p == pytest.approx(welch.pvalue)
    pooled = math.sqrt((11 * kept_target.var(ddof=1) + 10 * kept_control.var(ddof=1)) / 21)
    assert within.test.cohens_d == pytest.approx(
        (kept_target.mean() - kept_control.mean()) / pooled
    )
    # The file's own comparison, P1 -> P2 trial 3 on |det Phibar| and E_RMSE, is tested too.
    training = [c for c in analysis.comparisons if c.name == "training"]
    assert [c.measure for c in training] == ["abs_det_phibar", "e_rmse"]
    assert training[1].test is not None and training[1].test.stars == "**"
    data = analysis_json(analysis)
    assert "earlier_trial" not in data["comparisons"][-1]  # trial 1, as the study file says
    assert data["comparisons"][-1]["later_trial"] == 3


def test_an_actions_block_has_curves_of_the_measures_of_actions() -> None:
    plan = AnalysisPlan(
        ("S1", "S1"),
        (),
        baseline_phases=(1,),
        phase_trials=(1, 2),
        phase_demonstrations=("states", "actions"),
    )
    records = [SubmissionRecord("a", "target", 1, 0.3, 2.0, False)]
    records += [
        SubmissionRecord("a", "target", 2, 0.4, 1.0 / t, False, trial=t, action_error=0.5 / t)
        for t in (1, 2)
    ]
    analysis = analyse(records, plan)
    # |det Phibar| of given states does not apply; no record has E_l2.
    assert [c.measure for c in analysis.learning_curves] == ["e_rmse", "action_error"]
    errors = _curve(analysis, 2, "action_error").of_group("target")
    assert [(p.summary.mean, p.summary.sd) for p in errors] == [(0.5, None), (0.25, None)]
    assert [p.summary.n for p in _curve(analysis, 2, "action_error").of_group("control")] == [0, 0]


def test_the_report_tables_the_curve_and_the_figure_draws_it() -> None:
    analysis = analyse(_block_records(), PLAN)
    titles = [t.title for t in report_tables(analysis)]
    assert titles == [
        "Participants",
        "Per phase and group",
        "Learning curve: P2 (S1)",
        "Baseline check",
        "Comparisons",
        "Removed as outliers",
    ]
    text = render_markdown(analysis, curves_figure="learning_curves.png")
    assert (
        "| E_RMSE | 1 | 2.333 ± 1.528 (n = 3) | 4.000 ± 1.414 (n = 2) | target 0, control 1 |"
        in (text)
    )
    assert "| E_RMSE | 3 | 0.500 ± 0.354 (n = 2) | 3.000 ± 1.414 (n = 2) |" in text
    assert "![Each measure by trial" in text

    figure = learning_curve_figure(analysis)
    assert [ax.get_ylabel() for ax in figure.axes] == [
        "|det $\\bar{\\Phi}$|",
        "$E_{RMSE}$",
        "$E_{l2}$",
    ]
    e_rmse = figure.axes[1]
    assert e_rmse.get_xlabel() == "Trial"
    target_line, control_line = e_rmse.get_lines()
    np.testing.assert_allclose(target_line.get_xdata(), [1, 2, 3])
    np.testing.assert_allclose(target_line.get_ydata(), [7 / 3, 4 / 3, 0.5])
    np.testing.assert_allclose(control_line.get_ydata(), [4.0, 3.5, 3.0])
    assert [t.get_text() for t in e_rmse.get_legend().get_texts()] == ["Target", "Control"]
    assert len(e_rmse.collections) == 2  # an sd band per group


def test_the_papers_report_and_figure_are_as_before() -> None:
    plan = plan_from_phases(["S1", "S2", "S1", "S2", "S1", "S2"], guided_phases={3})
    records = [
        SubmissionRecord(f"{group}{i}", group, phase, 0.1 * i, 1.0 + phase, False)
        for group in ("target", "control")
        for i in range(3)
        for phase in range(1, 7)
    ]
    analysis = analyse(records, plan)
    assert analysis.learning_curves == ()
    assert set(analysis_json(analysis)) == {
        "groups",
        "n_participants",
        "n_diverged",
        "phases",
        "baselines",
        "comparisons",
    }
    tables = report_tables(analysis)
    assert [t.title for t in tables] == [
        "Participants",
        "Per phase and group",
        "Baseline check",
        "Comparisons",
        "Removed as outliers",
    ]
    assert tables[1].note == "Mean ± sd (ddof = 1) of every submission, before the outlier rule."
    assert len(tables[1].rows) == 12
    # The files write_report makes of it (no learning_curves.png) are held by test_report.py.
    text = render_markdown(analysis)
    assert "Learning curve" not in text and "learning_curves.png" not in text
    with pytest.raises(ValueError, match="no phase of several trials"):
        learning_curve_figure(analysis)


def _block_csv(path: Path) -> Path:
    """An exported submissions table of the trials study: five per group, the target
    group's E_RMSE falling by 0.5 a trial over the block."""
    rng = np.random.default_rng(9)
    lines = ["participant_id,group,phase,trial,abs_det_phibar,e_rmse,e_l2,diverged"]
    for group, gain in (("target", 1.0), ("control", 0.0)):
        for i in range(5):
            for phase, trial in ((1, 1), (2, 1), (2, 2), (2, 3), (3, 1)):
                e_rmse = 3.0 - gain * (trial - 1) / 2 * (phase == 2) + rng.normal(0, 0.2)
                lines.append(
                    f"{group}{i},{group},{phase},{trial},{rng.random():.4f},{e_rmse:.4f},"
                    f"{e_rmse / 2:.4f},false"
                )
    path.write_text("\n".join(lines) + "\n")
    return path


def test_teachlab_analyse_and_power_take_a_multi_trial_study(tmp_path: Path, capsys) -> None:
    study = tmp_path / "study.toml"
    study.write_text(TRIALS_FILE.read_text(encoding="utf-8"))
    source = _block_csv(tmp_path / "submissions.csv")
    out = tmp_path / "report"
    assert main(["analyse", "--csv", str(source), "--out", str(out), "--study", str(study)]) == 0
    written = capsys.readouterr().out.splitlines()
    assert sorted(Path(line).name for line in written) == [
        "analysis.json",
        "comparisons.png",
        "learning_curves.png",
        "report.html",
        "report.md",
    ]
    assert '<img src="learning_curves.png"' in (out / "report.html").read_text()
    assert "## Learning curve: P2 (S1)" in (out / "report.md").read_text()
    data = json.loads((out / "analysis.json").read_text())
    e_rmse = next(c for c in data["learning_curves"] if c["measure"] == "e_rmse")
    assert [p["summary"]["n"] for p in e_rmse["points"]] == [5] * 6

    powers = contrast_powers(data)
    assert [(row.label, row.measure) for row in powers] == [
        ("training: P1 -> P2 trial 3 (S1)", "abs_det_phibar"),
        ("training: P1 -> P2 trial 3 (S1)", "e_rmse"),
    ]
    assert powers[1].effect == data["comparisons"][1]["test"]["cohens_d"]
    assert main(["power", "--from", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| training: P1 -> P2 trial 3 (S1) | e_rmse | 5 + 5 |" in table


def test_a_pilots_sample_size_plan_names_the_trials_it_compares(tmp_path: Path) -> None:
    design = parse_design(TRIALS_FILE.read_text(encoding="utf-8"))
    records = read_submissions_csv(_block_csv(tmp_path / "submissions.csv"))
    data = PilotData(records, [r.participant_id for r in records], score_checks=0, seconds=1.0)
    description = PilotDescription("learner", participants=10, seed=1, server="in-process")
    write_pilot_report(data, design, description, tmp_path / "pilot")
    plan = json.loads((tmp_path / "pilot" / "power.json").read_text())
    training = plan["comparisons"][1]
    assert (training["label"], training["measure"]) == ("training: P1 -> P2 trial 3 (S1)", "e_rmse")
    assert training["n_per_group"] == [5, 5] and training["needed"]["n_per_group"] >= 2
    assert (
        "| training: P1 -> P2 trial 3 (S1) | e_rmse | 5 + 5 |"
        in (tmp_path / "pilot" / "pilot.md").read_text()
    )


def test_a_block_where_one_group_sees_the_optimal_action_is_guidance_for_the_baseline() -> None:
    """The follow-up's design: the baseline check covers the phases before the training
    block, not the block and the tests after it (replay alone, given to all, guides no one)."""
    design = parse_design(
        'skills = ["S1", "S2"]\n'
        '[[phases]]\nskill = "S1"\n[phases.feedback]\ntarget = ["replay"]\ncontrol = ["replay"]\n'
        '[[phases]]\nskill = "S2"\n'
        '[[phases]]\nskill = "S1"\ntrials = 4\ndemonstration = "actions"\nu_max = 20.0\n'
        "given_states = [{q = 0.5, qd = -1.0}, {q = -1.0, qd = 2.0}]\n"
        '[phases.feedback]\ntarget = ["optimal_action", "replay"]\ncontrol = ["replay"]\n'
        '[[phases]]\nskill = "S1"\n'
        '[[comparisons]]\nname = "training"\nmeasure = "e_l2"\n'
        "earlier = {phase = 1}\nlater = {phase = 3, trial = 4}\n"
    )
    plan = plan_from_design(design)
    assert plan.baseline_phases == (1, 2)
    assert (plan.phase_trials, plan.phase_demonstrations[2]) == ((1, 1, 4, 1), "actions")
