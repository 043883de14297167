"""Learner, index and demonstration evaluation for any robot (SPEC section 6), from the formulas."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from app.teaching import (
    A1,
    A2,
    S1,
    NotFittedError,
    PendulumFeatures,
    RidgeLearner,
    abs_det_phibar,
    evaluate_demonstration,
    get_robot,
    machine_teacher_optimum,
    phibar_volume,
    simulate_rollout,
    teacher_actions,
    teaching_index,
    teaching_score,
)
from app.teaching.learner import ridge_stack

ARM = get_robot("arm")
PENDULUM = get_robot("pendulum")
ARM_DOMAIN = ARM.domain()


def _arm_points(seed: int, n: int = 5) -> np.ndarray:
    return ARM.sample_domain(np.random.default_rng(seed), n, ARM_DOMAIN)


def test_ridge_for_two_outputs_is_the_direct_solve_of_spec_section_6() -> None:
    rng = np.random.default_rng(1)
    Phi = ARM.features(_arm_points(1, 7)).T  # s x N
    U = rng.normal(size=(2, 7))  # outputs x N
    lam = 0.05
    expected = U @ Phi.T @ np.linalg.inv(Phi @ Phi.T + lam * np.eye(5))
    learner = RidgeLearner(lam=lam).fit(Phi.T, U.T)
    np.testing.assert_allclose(learner.coef_, expected, rtol=1e-10)
    assert learner.coef_.shape == (2, 5) and learner.n_features_in_ == 5
    stacked = ridge_stack(np.stack([Phi.T, 2 * Phi.T]), np.stack([U.T, U.T]), lam)
    np.testing.assert_allclose(stacked[0], expected, rtol=1e-10)
    np.testing.assert_allclose(stacked[1], RidgeLearner(lam=lam).fit(2 * Phi.T, U.T).coef_)


def test_an_unfitted_learner_says_so() -> None:
    with pytest.raises(NotFittedError, match="not fitted"):
        RidgeLearner().predict(np.ones((2, 5)))


def test_e_l2_monte_carlo_matches_sigma2_trace_per_output() -> None:
    # lambda -> 0 and N = s: E||row_k(Theta~) - row_k(Theta*)||^2 = sigma^2 tr((Phi Phi^T)^-1).
    Phi = ARM.features(_arm_points(3)).T
    sigma, draws = 0.1, 20_000
    rng = np.random.default_rng(4)
    actions, eps = teacher_actions(A2.theta_star_matrix, Phi.T, sigma, rng, n_draws=draws)
    assert actions.shape == eps.shape == (5, 2, draws)
    assert np.std(eps) == pytest.approx(sigma, rel=0.02)
    F = np.broadcast_to(Phi.T, (draws, 5, 5))
    thetas = ridge_stack(np.array(F), np.moveaxis(actions, -1, 0), 1e-12)
    squared = np.sum((thetas - A2.theta_star_matrix) ** 2, axis=2)  # (draws, outputs)
    expected = sigma**2 * np.trace(np.linalg.inv(Phi @ Phi.T))
    np.testing.assert_allclose(squared.mean(axis=0), [expected, expected], rtol=0.05)


def test_the_arm_optimum_reaches_the_spec_value_and_scores_100() -> None:
    optimum = machine_teacher_optimum("arm", ARM_DOMAIN, 5)
    assert optimum.volume >= 0.1727
    assert np.all(ARM.contains(optimum.points, ARM_DOMAIN))
    assert teaching_index(ARM, optimum.points, ARM_DOMAIN) == pytest.approx(100.0)
    assert machine_teacher_optimum("arm", ARM_DOMAIN, 5) is optimum  # computed once


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (5, 4), elements=st.floats(0.0, 1.0)))
def test_the_arm_index_lies_in_0_100(u: np.ndarray) -> None:
    points = ARM.from_unit_cube(u, ARM_DOMAIN)
    index = teaching_index(ARM, points, ARM_DOMAIN)
    assert 0.0 <= index <= 100.0
    optimum = machine_teacher_optimum("arm", ARM_DOMAIN, 5)
    ratio = phibar_volume(ARM, points, ARM_DOMAIN) / optimum.volume
    assert index == pytest.approx(min(100.0, 100 * ratio ** (2 / 5)))


def _hand_phibar(points: list[list[float]]) -> np.ndarray:
    """Phibar (s x N) of SPEC section 6: (px / 2, py / 2, pxd / V, pyd / V, 1) / sqrt 5."""
    rows = [(px / 2, py / 2, pxd / 1.5, pyd / 1.5, 1.0) for px, py, pxd, pyd in points]
    return np.array(rows).T / math.sqrt(5)


def test_the_arm_index_is_the_d_efficiency_of_spec_section_6() -> None:
    """score = 100 (det G / det G*)^(1/s), G = (s/N) Phibar Phibar^T, computed here from
    the formula for a spread set at full speed: about 40, where the square root of the
    determinant ratio gave about 10."""
    points = [
        [0.2, 0.3, 1.5, 1.5],
        [1.8, 0.2, -1.5, 1.5],
        [0.3, 1.8, 1.5, -1.5],
        [1.2, 1.2, -1.5, -1.5],
        [0.6, 0.6, 1.5, -1.5],
    ]
    optimum = machine_teacher_optimum("arm", ARM_DOMAIN, 5)
    phibar, phibar_star = _hand_phibar(points), _hand_phibar(optimum.points.tolist())
    s, n = 5, 5
    det_g = np.linalg.det((s / n) * phibar @ phibar.T)
    det_g_star = np.linalg.det((s / n) * phibar_star @ phibar_star.T)
    expected = 100 * (det_g / det_g_star) ** (1 / s)

    assert teaching_index(ARM, points, ARM_DOMAIN) == pytest.approx(expected, rel=1e-9)
    assert 35 < expected < 45
    # The raw |det Phibar| beside it is unchanged: sqrt(det G) for N = s.
    assert phibar_volume(ARM, points, ARM_DOMAIN) == pytest.approx(math.sqrt(det_g), rel=1e-9)
    # Seven points: G = (5/7) Phibar Phibar^T, against the optimum of seven.
    seven = [*points, [1.0, 0.5, 0.5, -0.5], [0.4, 1.4, -1.0, 0.0]]
    optimum_7 = machine_teacher_optimum("arm", ARM_DOMAIN, 7)
    phibar_7, star_7 = _hand_phibar(seven), _hand_phibar(optimum_7.points.tolist())
    ratio = np.linalg.det(5 / 7 * phibar_7 @ phibar_7.T) / np.linalg.det(5 / 7 * star_7 @ star_7.T)
    assert teaching_index(ARM, seven, ARM_DOMAIN) == pytest.approx(100 * ratio ** (1 / 5))


@settings(max_examples=30, deadline=None)
@given(arrays(np.float64, (2, 5, 4), elements=st.floats(0.0, 1.0)))
def test_the_arm_index_orders_sets_as_their_determinants(u: np.ndarray) -> None:
    """A monotone map of det G: the better of two sets by |det Phibar| scores higher (so
    Spearman's rho of the index against anything is what it was)."""
    first, second = (ARM.from_unit_cube(one, ARM_DOMAIN) for one in u)
    volumes = [phibar_volume(ARM, points, ARM_DOMAIN) for points in (first, second)]
    indices = [teaching_index(ARM, points, ARM_DOMAIN) for points in (first, second)]
    if volumes[0] != volumes[1] and max(indices) < 100:
        assert (volumes[0] < volumes[1]) == (indices[0] < indices[1])


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-math.pi, math.pi), st.floats(-5.0, 5.0)), min_size=2, max_size=2)
)
def test_the_pendulum_index_is_the_papers_score(points: list[tuple[float, float]]) -> None:
    domain = PENDULUM.domain()
    assert machine_teacher_optimum("pendulum", domain, 2).volume == 1.0
    assert teaching_index(PENDULUM, points, domain) == teaching_score(points)


def test_n_below_s_cannot_identify_theta() -> None:
    with pytest.raises(ValueError, match="at least s = 5 via points"):
        machine_teacher_optimum("arm", ARM_DOMAIN, 4)


def test_a_noiseless_optimal_arm_demonstration_reproduces_the_skill() -> None:
    optimum = machine_teacher_optimum("arm", ARM_DOMAIN, 5)
    result = evaluate_demonstration(A1, optimum.points, np.zeros((5, 2)))
    assert result.theta_shape == (2, 5)
    np.testing.assert_allclose(np.reshape(result.theta, (2, 5)), A1.theta_star_matrix, atol=1e-5)
    assert result.score == pytest.approx(100.0)
    assert result.e_rmse < 1e-5 and result.e_l2 < 1e-5 and not result.diverged


def test_an_arm_demonstration_follows_the_formulas() -> None:
    points = _arm_points(7)
    eps = np.random.default_rng(8).normal(0.0, 0.1, size=(5, 2))
    result = evaluate_demonstration(A2, points, eps)
    Phi = np.vstack((points.T, np.ones(5)))
    U = A2.theta_star_matrix @ Phi + eps.T
    theta = U @ Phi.T @ np.linalg.inv(Phi @ Phi.T + 1e-6 * np.eye(5))
    np.testing.assert_allclose(result.phi, Phi)
    scale = np.array([2.0, 2.0, 1.5, 1.5, 1.0])[:, None]
    phibar = Phi / scale / math.sqrt(5)
    np.testing.assert_allclose(result.phibar, phibar)
    assert result.abs_det_phibar == pytest.approx(abs(np.linalg.det(phibar)))
    np.testing.assert_allclose(np.reshape(result.theta, (2, 5)), theta, rtol=1e-8, atol=1e-10)
    assert result.e_l2 == pytest.approx(np.linalg.norm(theta - A2.theta_star_matrix), rel=1e-8)
    target = ARM.simulate(A2.theta_star_matrix, A2.x0, 10.0).states
    learnt = ARM.simulate(theta, A2.x0, 10.0).states
    expected = np.mean(np.linalg.norm(learnt[1:] - target[1:], axis=1))
    assert result.e_rmse == pytest.approx(expected, rel=1e-6)


def test_an_arm_demonstration_outside_the_workspace_is_refused_with_the_reason() -> None:
    points = _arm_points(9)
    points[2, :2] = (1.8, 1.8)
    with pytest.raises(ValueError, match=r"point 3 is outside the domain: .* beyond the reachable"):
        evaluate_demonstration(A1, points, np.zeros((5, 2)))


def test_the_pendulum_skills_evaluate_as_before() -> None:
    # The generic robot path and the paper's path agree on a pendulum skill.
    points = [(1.2, 3.0), (-0.4, -2.5)]
    result = evaluate_demonstration(S1, points, [0.07, -0.12])
    assert result.theta_shape == (2,)
    e_rmse, _ = PENDULUM.rollout_rmse(result.theta, PENDULUM.simulate(S1.theta_star))
    assert result.e_rmse == e_rmse


def test_each_robot_describes_itself_for_the_browser_as_json() -> None:
    arm = json.loads(json.dumps(ARM.describe(ARM_DOMAIN)))
    assert arm["robot"] == "arm" and arm["kind"] == "arm"
    assert arm["link_lengths"] == [1.0, 1.0] and arm["max_reach"] == 2.0
    assert [(c["name"], c["unit"], c["range"]) for c in arm["coordinates"]] == [
        ("px", "m", [0.0, 2.0]),
        ("py", "m", [0.0, 2.0]),
        ("pxd", "m/s", [-1.5, 1.5]),
        ("pyd", "m/s", [-1.5, 1.5]),
    ]
    pendulum = json.loads(json.dumps(PENDULUM.describe(PENDULUM.domain(4.0))))
    assert (pendulum["n_outputs"], pendulum["n_features"], pendulum["dt"]) == (1, 2, 1e-4)
    angle, velocity = pendulum["coordinates"]
    assert angle["range"] == [-math.pi, math.pi] and angle["display_scale"] == 180 / math.pi
    assert velocity["range"] == [-4.0, 4.0] and velocity["unit"] == "rad/s"


def test_the_pendulum_robot_is_the_papers_pendulum() -> None:
    rollout = PENDULUM.simulate(S1.theta_star, duration=0.5)
    np.testing.assert_array_equal(
        rollout.states, simulate_rollout(S1.theta_star, duration=0.5).states
    )
    assert "qd = 6 is outside [-5, 5]" in str(PENDULUM.violation((0.0, 6.0), PENDULUM.domain()))
    assert PENDULUM.violation((3.0, -5.0), PENDULUM.domain()) is None


def test_an_arm_submission_stores_exactly_the_numbers_of_its_parts() -> None:
    # A submission validates its points and computes Phibar and its volume once; what it
    # stores must be bit for bit what the public functions give one by one. (N = 5 only:
    # the optimum of another N is a search of seconds.)
    for seed in range(6):
        points = _arm_points(100 + seed)
        eps = np.random.default_rng(seed).normal(0.0, 0.1, size=(5, 2))
        result = evaluate_demonstration(A1, points, eps)
        F = ARM.features(points)
        theta = RidgeLearner(lam=1e-6).fit(F, F @ A1.theta_star_matrix.T + eps).coef_
        assert result.phi == F.T.tolist()
        assert result.phibar == ARM.normalised_features(points, ARM_DOMAIN).T.tolist()
        assert result.abs_det_phibar == phibar_volume(ARM, points, ARM_DOMAIN)
        assert result.score == teaching_index(ARM, points, ARM_DOMAIN)
        assert result.theta == tuple(float(t) for t in theta.ravel())
        target = ARM.simulate(A1.theta_star_matrix, A1.x0, A1.duration)
        assert (result.e_rmse, result.diverged) == ARM.rollout_rmse(theta, target)


def test_a_pendulum_submission_stores_exactly_the_numbers_of_its_parts() -> None:
    rng = np.random.default_rng(5)
    for _ in range(8):
        points = np.column_stack((rng.uniform(-math.pi, math.pi, 2), rng.uniform(-5.0, 5.0, 2)))
        result = evaluate_demonstration(S1, points, rng.normal(0.0, 0.1, 2))
        assert result.abs_det_phibar == abs_det_phibar(points)
        assert result.score == teaching_score(points)
        assert result.phibar == PendulumFeatures().normalised(points, 5.0).T.tolist()
