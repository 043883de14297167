"""One demonstration, end to end: the teacher's noisy actions, learning, and its errors.

This is what the server stores for a submission and what ``teachlab verify`` recomputes,
so it is deterministic given the noise draws.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.teaching.features import PendulumFeatures, as_states
from app.teaching.learner import RidgeLearner
from app.teaching.metrics import l2_error
from app.teaching.pendulum import rollout_rmse, target_rollout
from app.teaching.quality import box_demonstration_quality, demonstration_quality
from app.teaching.robots.base import Domain
from app.teaching.skills import Skill


def teacher_actions(
    theta_star: ArrayLike,
    F: ArrayLike,
    sigma: float,
    rng: np.random.Generator,
    n_draws: int | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The teacher's actions u_i = theta*^T phi(x_i) + eps_i, eps_i ~ N(0, sigma^2)
    (eq. action_noise with the noise of the teacher model).

    For a robot with m outputs (``theta_star`` of shape (m, s), the arm's force) the
    actions are U_i = Theta* phi(x_i) + eps_i with eps_i ~ N(0, sigma^2 I_m): ``u`` and
    ``eps`` have shape (N, m), or (N, m, n_draws).

    Parameters
    ----------
    theta_star : array_like, shape (s,) or (m, s)
    F : array_like, shape (N, s)
        Feature rows phi(x_i).
    sigma : float
        Noise standard deviation >= 0.
    rng : numpy.random.Generator
    n_draws : int, optional
        Draw this many independent noise vectors at once (one column each), for
        repeated teaching on the same states.

    Returns
    -------
    u, eps : ndarray, each of shape (N,), or (N, n_draws) when ``n_draws`` is given
    """
    features = np.asarray(F, dtype=float)
    target = np.asarray(theta_star, dtype=float)
    if target.ndim == 2 and features.ndim == 2 and target.shape[1] == features.shape[1]:
        return _multi_output_actions(target, features, sigma, rng, n_draws)
    if features.ndim != 2 or target.shape != (features.shape[1],):
        raise ValueError(
            f"F must be (N, s) and theta_star (s,), got {features.shape} and {target.shape}"
        )
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite number >= 0, got {sigma}")
    if n_draws is None:
        eps = np.asarray(rng.normal(0.0, sigma, size=features.shape[0]), dtype=np.float64)
        return features @ target + eps, eps
    if n_draws < 1:
        raise ValueError(f"n_draws must be at least 1, got {n_draws}")
    draws = np.asarray(rng.normal(0.0, sigma, size=(n_draws, features.shape[0])), dtype=np.float64)
    return (features @ target)[:, None] + draws.T, draws.T


def _multi_output_actions(
    theta_star: NDArray[np.float64],
    features: NDArray[np.float64],
    sigma: float,
    rng: np.random.Generator,
    n_draws: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite number >= 0, got {sigma}")
    clean = features @ theta_star.T
    if n_draws is None:
        eps = rng.normal(0.0, sigma, size=clean.shape)
        return clean + eps, eps
    if n_draws < 1:
        raise ValueError(f"n_draws must be at least 1, got {n_draws}")
    eps = np.moveaxis(rng.normal(0.0, sigma, size=(n_draws, *clean.shape)), 0, -1)
    return clean[..., None] + eps, eps


@dataclass(frozen=True)
class DemonstrationResult:
    """Everything stored about one demonstration (plain Python values, all finite).

    Attributes
    ----------
    phi, phibar : list of list of float, shape (s, N)
        Raw and normalised feature matrices, one column per point.
    abs_det_phibar : float
        In [0, 1].
    score : float
        100 abs_det_phibar.
    theta : tuple of float
        The learnt Theta~ row by row: (k, d) for the pendulum, 10 numbers for the arm.
    e_rmse, e_l2 : float
        Behaviour and model errors against the skill (E_l2 the Frobenius norm).
    diverged : bool
        Whether the learnt rollout hit the divergence rule.
    theta_shape : tuple of int
        The shape of Theta~: (2,) for the pendulum (as ``theta`` has always been), (2, 5)
        for the arm.

    For a robot other than the pendulum, ``abs_det_phibar`` is sqrt(det G), G = (s/N)
    Phibar Phibar^T (the raw |det Phibar| for N = s), and ``score`` the index relative to
    the machine teacher's optimum, 100 (det G / det G*)^(1/s) (SPEC section 6,
    :func:`~app.teaching.quality.d_efficiency`).
    """

    phi: list[list[float]]
    phibar: list[list[float]]
    abs_det_phibar: float
    score: float
    theta: tuple[float, ...]
    e_rmse: float
    e_l2: float
    diverged: bool
    theta_shape: tuple[int, ...] = (2,)


def evaluate_demonstration(
    skill: Skill,
    points: ArrayLike,
    eps: ArrayLike,
    *,
    v_max: float = 5.0,
    lam: float = 1e-6,
    domain: Domain | None = None,
) -> DemonstrationResult:
    """Teach ``skill`` with the states ``points`` and the noise draws ``eps``.

    u = Phi^T theta* + eps; theta~ by ridge regression (eq. LipSolve); the learnt
    controller is rolled out from the skill's start state and compared with the target
    rollout (E_RMSE, eq. rmse) and theta* (E_l2, eq. l2norm).

    Parameters
    ----------
    skill : Skill
    points : array_like, shape (N, 2)
        The demonstrated states (q, qd), inside the box |qd| <= v_max; for another robot
        (N, n) via points in its coordinates, inside ``domain``.
    eps : array_like, shape (N,)
        The noise on the teacher's actions; (N, outputs) for a robot with several outputs.
    v_max : float, default 5.0
        The pendulum's velocity bound (ignored for another robot).
    lam : float, default 1e-6
    domain : Domain, optional
        The domain of another robot's via points (default: the robot's own); the
        pendulum's is the box of ``v_max``.
    """
    if skill.robot != "pendulum":
        return _evaluate_robot_demonstration(skill, points, eps, lam, domain)
    states = as_states(points)
    noise = np.asarray(eps, dtype=float)
    if noise.shape != (states.shape[0],) or not np.all(np.isfinite(noise)):
        raise ValueError(f"eps must be {states.shape[0]} finite numbers, one per point")
    quality = box_demonstration_quality(states, v_max)
    F = PendulumFeatures().transform(states)
    u = F @ np.asarray(skill.theta_star, dtype=float) + noise
    theta = RidgeLearner(lam=lam).fit(F, u).coef_
    e_rmse, diverged = rollout_rmse(theta, target_rollout(skill))
    return DemonstrationResult(
        phi=F.T.tolist(),
        phibar=quality.phibar.T.tolist(),
        abs_det_phibar=quality.volume,
        score=quality.index,
        theta=tuple(theta.tolist()),
        e_rmse=e_rmse,
        e_l2=l2_error(theta, skill.theta_star),
        diverged=diverged,
    )


def _evaluate_robot_demonstration(
    skill: Skill, points: ArrayLike, eps: ArrayLike, lam: float, domain: Domain | None
) -> DemonstrationResult:
    """:func:`evaluate_demonstration` for any robot: U = Phi^T Theta*^T + eps, Theta~ by
    ridge for each output, the learnt rollout against the target in the via-point
    coordinates (E_RMSE), the Frobenius norm of Theta~ - Theta* (E_l2).

    The points are validated once and Phibar, its volume and the index are computed once
    (:func:`demonstration_quality`): a submission's CPU beyond its rollout is these small
    numpy calls, so none is repeated."""
    robot = skill.robot_model
    region = robot.domain() if domain is None else domain
    states = robot.validate_points(points, region)
    noise = np.asarray(eps, dtype=float)
    shape = (states.shape[0], robot.n_outputs)
    if noise.shape != shape or not np.isfinite(noise).all():
        raise ValueError(f"eps must be finite numbers of shape {shape}, one row per point")
    if states.shape[0] < robot.n_features:
        raise ValueError(
            f"the {robot.name} needs at least s = {robot.n_features} via points, "
            f"got {states.shape[0]}"
        )
    quality = demonstration_quality(robot, states, region)
    theta_star = skill.theta_star_matrix
    F = robot.features(states)
    U = F @ theta_star.T + noise
    theta = RidgeLearner(lam=lam).fit(F, U).coef_
    e_rmse, diverged = robot.rollout_rmse(theta, target_rollout(skill))
    return DemonstrationResult(
        phi=F.T.tolist(),
        phibar=quality.phibar.T.tolist(),
        abs_det_phibar=quality.volume,
        score=quality.index,
        theta=tuple(theta.ravel().tolist()),
        e_rmse=e_rmse,
        e_l2=l2_error(theta, theta_star),
        diverged=diverged,
        theta_shape=theta.shape,
    )
