"""The ridge learner of eq. LipSolve and the error metrics of eqs. rmse and l2norm."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.teaching import RidgeLearner, l2_error, rmse_error


def test_ridge_equals_the_closed_form_of_eq_lipsolve() -> None:
    rng = np.random.default_rng(3)
    F = rng.normal(size=(7, 3))
    u = rng.normal(size=7)
    lam = 0.3
    Phi = F.T
    expected = np.linalg.inv(Phi @ Phi.T + lam * np.eye(3)) @ Phi @ u
    learner = RidgeLearner(lam=lam).fit(F, u)
    np.testing.assert_allclose(learner.coef_, expected, rtol=1e-12)
    np.testing.assert_allclose(learner.predict(F), F @ expected, rtol=1e-12)


def test_ridge_minimises_the_loss_of_eq_liploss() -> None:
    rng = np.random.default_rng(4)
    F = rng.normal(size=(5, 2))
    u = rng.normal(size=5)
    lam = 0.5
    theta = RidgeLearner(lam=lam).fit(F, u).coef_
    gradient = F.T @ (F @ theta - u) + lam * theta
    np.testing.assert_allclose(gradient, 0.0, atol=1e-12)


def test_ridge_recovers_theta_from_noiseless_square_data() -> None:
    F = np.array([[1.0, 0.0], [math.cos(0.4), math.sin(0.4)]])
    theta_star = np.array([9.81, 6.264])
    theta = RidgeLearner(lam=1e-12).fit(F, F @ theta_star).coef_
    np.testing.assert_allclose(theta, theta_star, rtol=1e-9)


def test_ridge_fits_several_action_columns_at_once() -> None:
    rng = np.random.default_rng(5)
    F = rng.normal(size=(4, 2))
    U = rng.normal(size=(4, 6))
    together = RidgeLearner().fit(F, U).coef_
    one_by_one = [RidgeLearner().fit(F, U[:, j]).coef_ for j in range(6)]
    assert together.shape == (6, 2)
    np.testing.assert_allclose(together, one_by_one, rtol=1e-12)


@pytest.mark.parametrize(
    ("F", "u", "message"),
    [
        (np.ones(3), np.ones(3), "shape"),
        (np.ones((3, 2)), np.ones(2), "rows of F"),
        (np.ones((3, 2)), np.ones((3, 2, 1)), "shape"),
        (np.array([[1.0, np.nan], [0.0, 1.0]]), np.ones(2), "finite"),
        (np.eye(2), np.array([1.0, np.inf]), "finite"),
    ],
)
def test_ridge_rejects_bad_input_with_a_message(F, u, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RidgeLearner().fit(F, u)


def test_ridge_rejects_negative_lambda_and_unfitted_predict() -> None:
    with pytest.raises(ValueError, match="lam"):
        RidgeLearner(lam=-1.0).fit(np.eye(2), np.ones(2))
    with pytest.raises(ValueError, match="not fitted"):
        RidgeLearner().predict(np.eye(2))
    with pytest.raises(ValueError, match="singular"):
        RidgeLearner(lam=0.0).fit(np.array([[1.0, 1.0]]), np.ones(1))


def test_rmse_is_the_mean_distance_after_the_start() -> None:
    target = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    learnt = np.array([[0.0, 0.0], [1.0, 3.0], [5.0, 4.0]])
    # distances at s = 1, 2: 3 and 5; the s = 0 term is left out of the mean.
    assert rmse_error(target, learnt) == pytest.approx(4.0)
    with pytest.raises(ValueError):
        rmse_error(target, learnt[:2])


def test_l2_error_is_the_euclidean_norm() -> None:
    assert l2_error((12.81, 4.0), (9.81, 0.0)) == pytest.approx(5.0)
    with pytest.raises(ValueError):
        l2_error((1.0,), (1.0, 2.0))
