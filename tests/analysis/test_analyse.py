"""The whole analysis on a table of submissions: changes, outliers, tests, baseline."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest
from scipy import stats

from app.analysis import SubmissionRecord, analyse, plan_from_phases

PLAN = plan_from_phases(["S1", "S2", "S1", "S2", "S1", "S2"], guided_phases={3})
N_PER_GROUP = 16


def _study(seed: int = 0) -> tuple[list[SubmissionRecord], dict[str, np.ndarray]]:
    """A 16 + 16 study whose P1 -> P3 changes of |det Phibar| are known per group.

    Control participant c15 has a diverged P3 rollout with a huge E_RMSE, and target
    participant t15 never reached P5.
    """
    rng = np.random.default_rng(seed)
    records: list[SubmissionRecord] = []
    det_change = {"target": rng.normal(0.4, 0.3, N_PER_GROUP), "control": rng.normal(0, 0.3, 16)}
    for group, prefix in (("target", "t"), ("control", "c")):
        for i in range(N_PER_GROUP):
            pid = f"{prefix}{i}"
            det = rng.uniform(0.05, 0.5, 6)
            rmse = rng.uniform(0.5, 2.0, 6)
            det[2] = det[0] + det_change[group][i]
            diverged = pid == "c15"
            if diverged:
                rmse[2] = 1e6
            for phase in range(1, 7):
                if pid == "t15" and phase == 5:
                    continue
                records.append(
                    SubmissionRecord(
                        pid,
                        group,
                        phase,
                        float(det[phase - 1]),
                        float(rmse[phase - 1]),
                        diverged and phase == 3,
                    )
                )
    return records, det_change


def _contrast(analysis, name: str, measure: str):
    return next(c for c in analysis.comparisons if c.name == name and c.measure == measure)


def test_guidance_compares_each_participants_change_between_the_groups() -> None:
    records, det_change = _study()
    analysis = analyse(records, PLAN)
    guidance = _contrast(analysis, "guidance", "abs_det_phibar")
    target, control = guidance.samples
    assert (target.group, control.group) == ("target", "control")
    assert target.summary.n == control.summary.n == 16
    assert target.summary.mean == pytest.approx(det_change["target"].mean())
    assert control.summary.sd == pytest.approx(det_change["control"].std(ddof=1))
    expected = stats.ttest_ind(det_change["target"], det_change["control"])
    assert guidance.test.t == pytest.approx(expected.statistic)
    assert guidance.test.p == pytest.approx(expected.pvalue)
    assert guidance.test.df == 30


def test_outlier_is_removed_named_and_leaves_df_29() -> None:
    records, _ = _study()
    analysis = analyse(records, PLAN)
    rmse = _contrast(analysis, "guidance", "e_rmse")
    target, control = rmse.samples
    assert [o.participant_id for o in control.removed] == ["c15"]
    assert control.removed[0].value > 9e5
    assert control.summary.n == 15 and target.summary.n == 16
    assert rmse.test.df == 29
    # Its diverged rollout is counted per phase, and not among the kept values.
    assert control.n_diverged == 0
    p3 = [s for s in analysis.phases if s.phase == 3 and s.group == "control"]
    assert {s.n_diverged for s in p3} == {1}
    assert analysis.n_diverged == 1


def test_participant_missing_a_phase_is_counted_not_compared() -> None:
    records, _ = _study()
    analysis = analyse(records, PLAN)
    retention = _contrast(analysis, "retention", "abs_det_phibar")
    assert retention.samples[0].n_missing == 1
    assert retention.samples[0].summary.n == 15
    assert _contrast(analysis, "guidance", "abs_det_phibar").samples[0].n_missing == 0


def test_baseline_compares_the_levels_of_the_first_phases() -> None:
    records, _ = _study()
    analysis = analyse(records, PLAN)
    assert [(b.later, b.measure) for b in analysis.baselines] == [
        (1, "abs_det_phibar"),
        (1, "e_rmse"),
        (2, "abs_det_phibar"),
        (2, "e_rmse"),
    ]
    p2_det = analysis.baselines[2]
    target = [r.abs_det_phibar for r in records if r.phase == 2 and r.group == "target"]
    control = [r.abs_det_phibar for r in records if r.phase == 2 and r.group == "control"]
    assert p2_det.earlier is None
    assert p2_det.test.t == pytest.approx(stats.ttest_ind(target, control).statistic)


def test_analysis_is_json_without_nan() -> None:
    records, _ = _study()
    analysis = analyse(records, PLAN)
    text = json.dumps(asdict(analysis), allow_nan=False)
    assert json.loads(text)["n_participants"] == {"target": 16, "control": 16}


def test_analysis_of_a_small_study_has_no_tests_but_still_summarises() -> None:
    records = [SubmissionRecord("a", "target", 1, 0.3, 1.0, False)]
    analysis = analyse(records, PLAN)
    assert all(c.test is None for c in analysis.baselines + analysis.comparisons)
    p1_target = [s for s in analysis.phases if s.phase == 1 and s.group == "target"]
    assert [s.summary.mean for s in p1_target] == [0.3, 1.0]
    json.dumps(asdict(analysis), allow_nan=False)


def test_empty_study_is_refused() -> None:
    with pytest.raises(ValueError, match="no submissions to analyse"):
        analyse([], PLAN)


def test_duplicate_submission_is_refused() -> None:
    record = SubmissionRecord("a", "target", 1, 0.3, 1.0, False)
    with pytest.raises(ValueError, match="participant a has two submissions for phase 1"):
        analyse([record, record], PLAN)


def test_phase_beyond_the_study_is_refused() -> None:
    with pytest.raises(ValueError, match=r"phase\(s\) \[7\], but the study has 6 phases"):
        analyse([SubmissionRecord("a", "target", 7, 0.3, 1.0, False)], PLAN)
