"""Sample sizes of the two-tailed two-sample t-test, against published values and simulation."""

import numpy as np
import pytest
from scipy import stats

from app.bots.power import contrast_powers, power_table_markdown, sample_size, t_test_power


@pytest.mark.parametrize(
    ("effect", "expected"),
    # Cohen (1988) / G*Power, two-tailed, alpha 0.05, power 0.8: small, medium, large, d = 1.
    [(0.5, 64), (0.8, 26), (0.2, 394), (1.0, 17), (-0.5, 64)],
)
def test_sample_size_matches_published_tables(effect: float, expected: int) -> None:
    assert sample_size(effect, alpha=0.05, power=0.8).n_per_group == expected


def test_sample_size_is_the_smallest_that_reaches_the_goal() -> None:
    result = sample_size(0.5, alpha=0.01, power=0.9)
    assert result.achieved_power >= 0.9
    assert t_test_power(0.5, result.n_per_group - 1, result.n_per_group - 1, 0.01) < 0.9
    assert result.n_total == 2 * result.n_per_group


def test_stricter_alpha_or_higher_power_needs_more_participants() -> None:
    base = sample_size(0.5).n_per_group
    assert sample_size(0.5, alpha=0.01).n_per_group > base
    assert sample_size(0.5, power=0.95).n_per_group > base


def test_power_of_a_nil_effect_is_the_false_positive_rate() -> None:
    assert t_test_power(0.0, 16, 16, alpha=0.05) == pytest.approx(0.05, abs=1e-12)


def test_power_agrees_with_simulated_t_tests() -> None:
    rng = np.random.default_rng(3)
    n1, n2, d, reps = 12, 20, 0.9, 20_000
    target = rng.normal(d, 1.0, (reps, n1))
    control = rng.normal(0.0, 1.0, (reps, n2))
    p = stats.ttest_ind(target, control, axis=1).pvalue
    simulated = np.mean(p < 0.05)
    standard_error = np.sqrt(simulated * (1 - simulated) / reps)
    assert t_test_power(d, n1, n2, 0.05) == pytest.approx(simulated, abs=4 * standard_error)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"effect": 0.0}, "other than 0"),
        ({"effect": float("nan")}, "finite"),
        ({"effect": 0.5, "alpha": 1.5}, "alpha"),
        ({"effect": 0.5, "power": 0.0}, "power"),
        ({"effect": 0.5, "alpha": 0.5, "power": 0.4}, "larger than alpha"),
        ({"effect": 1e-5}, "more than"),
    ],
)
def test_impossible_requests_name_the_bad_value(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        sample_size(**kwargs)


def test_power_needs_two_per_group() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        t_test_power(0.5, 1, 10)


def test_power_of_a_huge_effect_is_one_not_nan() -> None:
    # A pilot group of two whose values hardly differ gives such effects; scipy's noncentral
    # t returns NaN for some of them (d = 50 here), which power.json cannot hold.
    effects = [5.0, 10.0, 20.0, 50.0, 100.0, 1e3, 1e6]
    powers = [t_test_power(d, 2, 2) for d in effects]
    assert all(0.0 <= p <= 1.0 for p in powers)
    assert powers == sorted(powers)
    assert powers[-1] == 1.0


def analysis_document(effects: list[float | None]) -> dict:
    return {
        "comparisons": [
            {
                "label": f"c{i}",
                "measure": "abs_det_phibar",
                "samples": [{"summary": {"n": 16}}, {"summary": {"n": 16}}],
                "test": None if d is None else {"cohens_d": d},
            }
            for i, d in enumerate(effects)
        ]
    }


def test_contrast_powers_plan_each_comparison() -> None:
    rows = contrast_powers(analysis_document([0.5, None, 1e-6]))
    assert rows[0].needed is not None and rows[0].needed.n_per_group == 64
    assert rows[0].pilot_power == pytest.approx(t_test_power(0.5, 16, 16))
    assert rows[1].effect is None and rows[1].needed is None
    assert rows[2].needed is None
    table = power_table_markdown(rows, 0.05, 0.8)
    assert "| c0 | abs_det_phibar | 16 + 16 | 0.500 |" in table
    assert "no test in this data" in table and "effect too small to plan for" in table


def test_contrast_powers_refuse_other_documents() -> None:
    with pytest.raises(ValueError, match="not an analysis document"):
        contrast_powers({"comparisons": [{"label": "x"}]})
