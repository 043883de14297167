"""One demonstration end to end, as the server stores it (contract of app.teaching)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.teaching import (
    S1,
    S2,
    SKILLS,
    Skill,
    evaluate_demonstration,
    get_skill,
    register_skill,
    teacher_actions,
)

from .reference import rk4_reference


def test_noiseless_optimal_demonstration_reproduces_the_skill() -> None:
    result = evaluate_demonstration(S2, [(math.pi / 2, 5.0), (-math.pi / 2, 5.0)], [0.0, 0.0])
    assert result.score == pytest.approx(100.0)
    assert result.abs_det_phibar == pytest.approx(1.0)
    assert result.theta == pytest.approx(S2.theta_star, rel=1e-5)
    assert result.e_l2 < 1e-5
    assert result.e_rmse < 1e-5
    assert not result.diverged


def test_result_follows_the_formulas() -> None:
    points = np.array([(1.2, 3.0), (-0.4, -2.5)])
    eps = np.array([0.07, -0.12])
    result = evaluate_demonstration(S1, points, eps, lam=1e-6)
    Phi = np.vstack((np.sin(points[:, 0]), points[:, 1]))
    u = Phi.T @ np.array(S1.theta_star) + eps
    theta = np.linalg.solve(Phi @ Phi.T + 1e-6 * np.eye(2), Phi @ u)
    np.testing.assert_allclose(result.phi, Phi)
    phibar = np.vstack((Phi[0], Phi[1] / 5.0)) / math.sqrt(2)
    np.testing.assert_allclose(result.phibar, phibar)
    assert result.abs_det_phibar == pytest.approx(abs(np.linalg.det(phibar)))
    assert result.score == pytest.approx(100 * abs(np.linalg.det(phibar)))
    assert result.theta == pytest.approx(tuple(theta), rel=1e-10)
    assert result.e_l2 == pytest.approx(np.linalg.norm(theta - S1.theta_star), rel=1e-10)
    # E_RMSE against both 3 s rollouts in plain Python.
    learnt = np.array(rk4_reference(*theta, S1.x0, 1e-4, 30000))
    target = np.array(rk4_reference(*S1.theta_star, S1.x0, 1e-4, 30000))
    expected = np.mean(np.linalg.norm(learnt[1:] - target[1:], axis=1))
    assert result.e_rmse == pytest.approx(expected, rel=1e-9)


def test_degenerate_demonstration_gives_finite_results() -> None:
    result = evaluate_demonstration(S1, [(1e-3, 1e-3), (1e-3, 1e-3)], [0.1, -0.1])
    assert result.score == pytest.approx(0.0, abs=1e-9)
    values = [*result.theta, result.e_rmse, result.e_l2, result.abs_det_phibar]
    assert all(math.isfinite(v) for v in values)


def test_demonstration_rejects_mismatched_noise() -> None:
    with pytest.raises(ValueError, match="eps"):
        evaluate_demonstration(S1, [(0.0, 1.0), (1.0, 0.0)], [0.1])


def test_teacher_actions_add_seeded_gaussian_noise() -> None:
    F = np.array([[1.0, 0.0], [0.5, 2.0], [0.0, 1.0]])
    u, eps = teacher_actions(S2.theta_star, F, 0.1, np.random.default_rng(9))
    np.testing.assert_allclose(eps, np.random.default_rng(9).normal(0.0, 0.1, 3))
    np.testing.assert_allclose(u, F @ np.array(S2.theta_star) + eps)


def test_skills_of_spec_section_1_and_the_registry() -> None:
    assert get_skill("S1").theta_star == (9.81, 0.0)
    assert get_skill("S2").theta_star == pytest.approx((9.81, 2 * math.sqrt(9.81)))
    assert S1.x0 == (math.pi / 2, 0.0) and S1.duration == 3.0
    with pytest.raises(KeyError, match="S1, S2"):
        get_skill("S9")
    custom = register_skill(Skill(name="test-slow", theta_star=(4.0, 1.0)))
    assert SKILLS["test-slow"] is custom
    with pytest.raises(ValueError, match="already registered"):
        register_skill(Skill(name="S1", theta_star=(1.0, 0.0)))
    with pytest.raises(ValueError, match="duration"):
        Skill(name="bad", theta_star=(1.0, 0.0), duration=0.0)
