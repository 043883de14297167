"""The statistics agree with scipy.stats and with the paper's reported tests."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from app.analysis import outlier_mask, significance_stars, summarise, two_sample_test


def _with_moments(mean: float, sd: float, n: int, ddof: int, seed: int) -> np.ndarray:
    """n values whose mean and standard deviation (with ``ddof``) are exactly the given ones."""
    z = np.random.default_rng(seed).standard_normal(n)
    z = (z - z.mean()) / z.std(ddof=ddof)
    return mean + sd * z


@pytest.mark.parametrize("sizes", [(16, 16), (5, 9), (30, 12), (2, 2)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_student_and_welch_agree_with_scipy_ttest_ind(sizes: tuple[int, int], seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = rng.normal(0.3, 0.5, sizes[0])
    b = rng.normal(0.0, 1.2, sizes[1])
    result = two_sample_test(a, b)
    student = stats.ttest_ind(a, b, equal_var=True)
    welch = stats.ttest_ind(a, b, equal_var=False)
    assert result is not None
    assert result.t == pytest.approx(student.statistic, rel=1e-12)
    assert result.p == pytest.approx(student.pvalue, rel=1e-12)
    assert result.df == sizes[0] + sizes[1] - 2
    assert result.welch_t == pytest.approx(welch.statistic, rel=1e-12)
    assert result.welch_p == pytest.approx(welch.pvalue, rel=1e-12)
    assert result.welch_df == pytest.approx(welch.df, rel=1e-12)
    assert result.mean_difference == pytest.approx(a.mean() - b.mean(), rel=1e-12)


def test_confidence_interval_is_difference_plus_minus_t_quantile_times_standard_error() -> None:
    rng = np.random.default_rng(7)
    a, b = rng.normal(1.0, 1.0, 12), rng.normal(0.0, 2.0, 20)
    result = two_sample_test(a, b)
    df = 30
    pooled = ((11 * a.var(ddof=1)) + (19 * b.var(ddof=1))) / df
    half_width = stats.t.ppf(0.975, df) * math.sqrt(pooled * (1 / 12 + 1 / 20))
    assert result is not None
    assert result.ci_low == pytest.approx(a.mean() - b.mean() - half_width, rel=1e-10)
    assert result.ci_high == pytest.approx(a.mean() - b.mean() + half_width, rel=1e-10)


def test_cohens_d_is_mean_difference_over_pooled_sd() -> None:
    # Both groups have sample sd 2, so the pooled sd is 2 and d = (1.5 - 0.5) / 2.
    a = _with_moments(1.5, 2.0, 10, ddof=1, seed=3)
    b = _with_moments(0.5, 2.0, 25, ddof=1, seed=4)
    result = two_sample_test(a, b)
    assert result is not None
    assert result.cohens_d == pytest.approx(0.5, rel=1e-12)


@pytest.mark.parametrize(
    ("target", "control"),
    [
        # P1 -> P3 and P2 -> P6 of the paper's figure "Difference in teaching quality ...".
        ((0.386569619579299, 0.415541800199779), (-0.039592274043587, 0.420986802745297)),
        ((0.346026741798924, 0.313407061873178), (-0.013313476875, 0.521055663127769)),
    ],
)
def test_paper_group_summaries_give_the_t_and_p_they_imply(
    target: tuple[float, float], control: tuple[float, float]
) -> None:
    a = _with_moments(*target, 16, ddof=1, seed=10)
    b = _with_moments(*control, 16, ddof=1, seed=11)
    result = two_sample_test(a, b)
    implied = stats.ttest_ind_from_stats(*target, 16, *control, 16, equal_var=True)
    implied_welch = stats.ttest_ind_from_stats(*target, 16, *control, 16, equal_var=False)
    assert result is not None
    assert result.df == 30
    assert result.t == pytest.approx(implied.statistic, rel=1e-10)
    assert result.p == pytest.approx(implied.pvalue, rel=1e-10)
    assert result.welch_t == pytest.approx(implied_welch.statistic, rel=1e-10)
    assert result.welch_p == pytest.approx(implied_welch.pvalue, rel=1e-10)


@pytest.mark.parametrize(
    ("target", "control", "t", "p", "stars"),
    [
        (
            (0.386569619579299, 0.415541800199779),
            (-0.039592274043587, 0.420986802745297),
            2.790,
            0.009,
            "**",
        ),
        (
            (0.346026741798924, 0.313407061873178),
            (-0.013313476875, 0.521055663127769),
            2.289,
            0.029,
            "*",
        ),
    ],
)
def test_paper_reported_t_follows_when_figure_sds_are_population_sds(
    target: tuple[float, float], control: tuple[float, float], t: float, p: float, stars: str
) -> None:
    # The paper's t(30) = 2.790 and 2.289 are what its figure's sds give as ddof = 0 sds.
    a = _with_moments(*target, 16, ddof=0, seed=20)
    b = _with_moments(*control, 16, ddof=0, seed=21)
    result = two_sample_test(a, b)
    assert result is not None
    assert round(result.t, 3) == t
    assert round(result.p, 3) == p
    assert result.stars == stars


def test_single_spike_is_an_outlier_from_eleven_values_on() -> None:
    # n - 1 zeros and one a: mean a/n, sd |a|/sqrt(n), so the spike lies (n - 1)/sqrt(n) sd
    # from the mean, beyond 3 sd exactly when n >= 11, whatever a is.
    for a in (1e-3, 1.0, -250.0):
        assert not outlier_mask([0.0] * 9 + [a]).any()
        assert outlier_mask([0.0] * 10 + [a]).tolist() == [False] * 10 + [True]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=40),
    st.floats(0.5, 4.0),
)
def test_outlier_rule_removes_exactly_the_values_outside_mean_plus_minus_k_sd(
    values: list[float], k: float
) -> None:
    x = np.array(values)
    mean = sum(values) / len(values)
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))
    mask = outlier_mask(values, k)
    for value, removed in zip(x, mask, strict=True):
        distance = abs(value - mean)
        # Leave a rounding margin around the bound itself.
        if distance > k * sd * (1 + 1e-9) + 1e-9:
            assert removed
        elif distance < k * sd * (1 - 1e-9) - 1e-9:
            assert not removed


def test_no_test_without_two_values_per_group() -> None:
    assert two_sample_test([1.0], [1.0, 2.0, 3.0]) is None
    assert two_sample_test([1.0, 2.0], []) is None


def test_constant_groups_give_none_not_nan() -> None:
    result = two_sample_test([1.0, 1.0, 1.0], [1.0, 1.0])
    assert result is not None
    assert result.t is None and result.p is None and result.cohens_d is None
    assert result.mean_difference == 0.0


def test_summary_uses_the_sample_sd() -> None:
    summary = summarise([1.0, 2.0, 3.0, 4.0])
    assert summary.n == 4
    assert summary.mean == 2.5
    assert summary.sd == pytest.approx(math.sqrt(5 / 3))
    assert summarise([2.0]).sd is None
    assert summarise([]).mean is None


@pytest.mark.parametrize(
    ("p", "stars"), [(0.0099, "**"), (0.01, "*"), (0.049, "*"), (0.05, ""), (None, "")]
)
def test_stars_mark_p_below_0_05_and_0_01(p: float | None, stars: str) -> None:
    assert significance_stars(p) == stars


def test_groups_constant_up_to_rounding_give_no_t() -> None:
    # 0.1 + 0.2 and 0.3 differ in the last bit only: no real spread, so no test statistic.
    result = two_sample_test([0.1 + 0.2, 0.3, 0.3], [0.7, 0.7])
    assert result is not None
    assert result.t is None and result.p is None
    assert result.mean_difference == pytest.approx(-0.4)


def test_one_constant_group_is_tested_with_the_other_groups_variance() -> None:
    # Two participants with the same points give equal values: the pooled variance is
    # then ((n1 - 1) * 0 + (n2 - 1) s2^2) / (n1 + n2 - 2), and scipy's t uses it.
    a, b = [0.5, 0.5, 0.5], [0.1, 0.3, 0.2, 0.4]
    result = two_sample_test(a, b)
    pooled = 3 * np.var(b, ddof=1) / 5
    assert result is not None
    assert result.t == pytest.approx((0.5 - 0.25) / math.sqrt(pooled * (1 / 3 + 1 / 4)))
