"""The teaching quality index, the expected teaching risk and the optimal demonstrations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.teaching import (
    PendulumFeatures,
    RidgeLearner,
    abs_det_phibar,
    expected_teaching_risk,
    optimal_demonstrations,
    teaching_score,
)

V = 5.0
angles = st.floats(-math.pi, math.pi)
velocities = st.floats(-V, V)
box_points = st.lists(st.tuples(angles, velocities), min_size=1, max_size=6)


def phi2d(w: float) -> np.ndarray:
    """Eq. Phi2d: unit feature columns at the angle w."""
    return np.array([[1.0, math.cos(w)], [0.0, math.sin(w)]])


def points_with_raw_features(columns: np.ndarray) -> np.ndarray:
    """States whose raw pendulum features phi = (sin q, qd) are the given columns."""
    return np.column_stack((np.arcsin(columns[0]), columns[1]))


@pytest.mark.parametrize("k", range(1, 19))
def test_abs_det_of_phi2d_is_abs_sin_w(k: int) -> None:
    w = k * math.pi / 36
    points = points_with_raw_features(phi2d(w))
    assert abs(np.linalg.det(PendulumFeatures().transform(points).T)) == pytest.approx(
        abs(math.sin(w)), rel=1e-12
    )
    # With V = 1 the normalised features are phi / sqrt(2), so |det Phibar| = |sin w| / 2.
    assert abs_det_phibar(points, v_max=1.0) == pytest.approx(abs(math.sin(w)) / 2, rel=1e-12)


@settings(max_examples=300, deadline=None)
@given(box_points)
def test_index_lies_in_0_100_and_never_beats_the_optimum(points: list) -> None:
    score = teaching_score(points, V)
    assert 0.0 <= score <= 100.0
    if len(points) % 2 == 0 and len(points) >= 2:
        assert score <= optimal_demonstrations(len(points), V).score + 1e-9


@settings(max_examples=100, deadline=None)
@given(st.tuples(angles, velocities), st.tuples(angles, velocities))
def test_index_of_two_points_is_100_abs_det(a: tuple, b: tuple) -> None:
    phibar = np.array([[math.sin(a[0]), math.sin(b[0])], [a[1] / V, b[1] / V]]) / math.sqrt(2)
    expected = 100 * abs(phibar[0, 0] * phibar[1, 1] - phibar[0, 1] * phibar[1, 0])
    assert teaching_score([a, b], V) == pytest.approx(expected, abs=1e-9)
    assert teaching_score([b, a], V) == pytest.approx(teaching_score([a, b], V), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(box_points)
def test_repeating_a_demonstration_keeps_its_index(points: list) -> None:
    # (s/N) Phibar Phibar^T is unchanged when every point is given twice.
    assert teaching_score(points + points, V) == pytest.approx(teaching_score(points, V), abs=1e-9)


def test_index_is_100_at_the_corners_of_spec_section_2() -> None:
    assert teaching_score([(math.pi / 2, V), (-math.pi / 2, V)], V) == pytest.approx(100.0)
    assert teaching_score([(0.0, 0.0), (1.0, 2.0)], V) == 0.0


def test_index_rejects_points_outside_the_box() -> None:
    with pytest.raises(ValueError, match="outside"):
        teaching_score([(math.pi / 2, 6.0), (1.0, 0.0)], V)
    with pytest.raises(ValueError, match="shape"):
        teaching_score([0.0, 1.0], V)


def test_optimum_on_the_default_box_is_the_closed_form() -> None:
    best = optimal_demonstrations(2, V)
    assert best.score == pytest.approx(100.0, abs=1e-9)
    assert sorted(best.points[:, 0]) == pytest.approx([-math.pi / 2, math.pi / 2])
    np.testing.assert_allclose(np.abs(best.points[:, 1]), V)
    assert optimal_demonstrations(4, V).score == pytest.approx(100.0, abs=1e-9)


def test_numeric_search_matches_the_closed_form_on_the_default_box() -> None:
    class SameFeatures:
        """The pendulum's features behind another class, so the numeric search runs."""

        n_features = 2
        transform = PendulumFeatures().transform
        normalised = PendulumFeatures().normalised

    searched = optimal_demonstrations(2, V, feature_map=SameFeatures(), rng=1)
    assert searched.score == pytest.approx(100.0, abs=1e-6)
    np.testing.assert_allclose(np.abs(np.sin(searched.points[:, 0])), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.abs(searched.points[:, 1]), V, atol=1e-4)


def test_numeric_search_finds_the_optimum_of_a_narrow_box() -> None:
    # On q in [0, pi/4] sin q <= sin(pi/4), and det((sin q1, qd1/V), (sin q2, qd2/V)) / 2
    # is at most sin(pi/4): reached at (pi/4, V) with (pi/4, -V).
    best = optimal_demonstrations(2, V, q_range=(0.0, math.pi / 4), rng=2)
    assert best.score == pytest.approx(100 * math.sin(math.pi / 4), abs=1e-6)
    np.testing.assert_allclose(best.points[:, 0], math.pi / 4, atol=1e-4)
    assert sorted(best.points[:, 1]) == pytest.approx([-V, V], abs=1e-4)


def test_optimum_rejects_too_few_points_and_bad_boxes() -> None:
    with pytest.raises(ValueError, match="n_points"):
        optimal_demonstrations(1, V)
    with pytest.raises(ValueError, match="q_range"):
        optimal_demonstrations(2, V, q_range=(1.0, 0.0))


def test_expected_risk_of_phi2d_is_2_sigma2_over_sin2_w_for_small_lambda() -> None:
    for w in (math.pi / 36, math.pi / 6, math.pi / 2):
        risk = expected_teaching_risk(phi2d(w), 0.1, 1e-12, (9.81, 0.0))
        assert risk == pytest.approx(2 * 0.01 / math.sin(w) ** 2, rel=1e-6)


def test_monte_carlo_mean_of_squared_l2_error_matches_sigma2_trace() -> None:
    sigma, theta_star, w = 0.1, np.array([9.81, 0.0]), math.pi / 9
    Phi = phi2d(w)
    rng = np.random.default_rng(11)
    eps = rng.normal(0.0, sigma, size=(2, 20000))
    theta = RidgeLearner().fit(Phi.T, (Phi.T @ theta_star)[:, None] + eps).coef_
    squared = np.sum((theta - theta_star) ** 2, axis=1)
    standard_error = squared.std(ddof=1) / math.sqrt(squared.size)
    expected = sigma**2 * np.trace(np.linalg.inv(Phi @ Phi.T))
    assert expected == pytest.approx(2 * sigma**2 / math.sin(w) ** 2)
    # Three standard errors: a correct estimator passes for all but 0.3% of seeds.
    assert abs(squared.mean() - expected) < 3 * standard_error


@pytest.mark.parametrize(
    "Phi",
    [phi2d(math.pi / 5), np.array([[0.3, -0.2, 0.5], [0.1, 0.4, -0.3]])],
    ids=["square", "three-points"],
)
def test_expected_risk_of_eq_trisk_mse_matches_monte_carlo(Phi: np.ndarray) -> None:
    # A large lambda so that the bias term of eq. trisk_mse matters.
    sigma, lam, theta_star = 0.2, 0.05, np.array([9.81, 6.264])
    rng = np.random.default_rng(12)
    eps = rng.normal(0.0, sigma, size=(Phi.shape[1], 40000))
    theta = RidgeLearner(lam=lam).fit(Phi.T, (Phi.T @ theta_star)[:, None] + eps).coef_
    squared = np.sum((theta - theta_star) ** 2, axis=1)
    standard_error = squared.std(ddof=1) / math.sqrt(squared.size)
    risk = expected_teaching_risk(Phi, sigma, lam, theta_star)
    assert abs(squared.mean() - risk) < 3 * standard_error


def test_expected_risk_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError):
        expected_teaching_risk(np.eye(2), 0.1, 1e-6, (1.0, 2.0, 3.0))


class TrigFeatures:
    """Another LiP feature map, phi(x) = (sin q, cos q, qd), through the same protocol."""

    n_features = 3

    def transform(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        return np.column_stack((np.sin(X[:, 0]), np.cos(X[:, 0]), X[:, 1]))

    def normalised(self, X, v_max: float) -> np.ndarray:
        return self.transform(X) * np.array([1.0, 1.0, 1.0 / v_max]) / math.sqrt(2)


def test_another_feature_map_plugs_into_the_index_and_the_search() -> None:
    fmap = TrigFeatures()
    best = optimal_demonstrations(3, V, feature_map=fmap, rng=3)
    assert best.points.shape == (3, 2)
    assert np.all(np.abs(best.points[:, 1]) <= V)
    rng = np.random.default_rng(4)
    for _ in range(300):
        points = np.column_stack((rng.uniform(-math.pi, math.pi, 3), rng.uniform(-V, V, 3)))
        assert 0.0 <= teaching_score(points, V, fmap) <= best.score + 1e-9
    # |det| of three columns of norm <= 1 is at most 1; four points may repeat an axis.
    assert 0.0 < best.score <= 100.0
