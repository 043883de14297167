"""The comparisons follow from the study's phase table (SPEC sections 4 and 5)."""

from __future__ import annotations

import pytest

from app.analysis import Comparison, plan_from_design, plan_from_phases
from app.design import default_design

SPEC_PHASES = ["S1", "S2", "S1", "S2", "S1", "S2"]


def test_spec_study_gives_the_four_named_comparisons_and_the_baseline_phases() -> None:
    plan = plan_from_phases(SPEC_PHASES, guided_phases={3})
    assert plan.comparisons == (
        Comparison("guidance", "S1", 1, 3),
        Comparison("retention", "S1", 1, 5),
        Comparison("generalisation", "S2", 2, 6),
        Comparison("transfer", "S2", 2, 4),
    )
    assert plan.baseline_phases == (1, 2)
    assert plan.comparisons[0].label == "guidance: P1 -> P3 (S1)"


def test_a_study_with_one_phase_per_skill_after_guidance_has_no_transfer() -> None:
    plan = plan_from_phases(["S1", "S2", "S1", "S1", "S2"], guided_phases={3})
    assert plan.comparisons == (
        Comparison("guidance", "S1", 1, 3),
        Comparison("retention", "S1", 1, 4),
        Comparison("generalisation", "S2", 2, 5),
    )


def test_a_study_without_guidance_only_checks_the_groups_agree_everywhere() -> None:
    plan = plan_from_phases(["S1", "S2"], guided_phases=set())
    assert plan.comparisons == ()
    assert plan.baseline_phases == (1, 2)


def test_guided_phase_outside_the_study_is_refused() -> None:
    with pytest.raises(ValueError, match=r"guided phase\(s\) \[7\] not among phases 1..6"):
        plan_from_phases(SPEC_PHASES, guided_phases={7})


def test_default_design_gives_the_spec_plan() -> None:
    assert plan_from_design(default_design()) == plan_from_phases(SPEC_PHASES, guided_phases={3})
