"""The machine teacher: the teaching quality index, the expected teaching risk and the
optimal demonstrations (paper section "Condition for Optimal Demonstrations")."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.teaching.features import FeatureMap, PendulumFeatures, as_states
from app.teaching.robots.base import Domain, Robot
from app.teaching.robots.registry import get_robot

_NORM_SLACK = 1e-9
"""Rounding allowance on ||phibar|| <= 1 for points on the box's edge."""


def _normalised_features(
    points: ArrayLike, v_max: float, feature_map: FeatureMap | None
) -> NDArray[np.float64]:
    fmap = PendulumFeatures() if feature_map is None else feature_map
    phibar = fmap.normalised(as_states(points), v_max)
    if phibar.shape[0] == 0:
        raise ValueError("a demonstration needs at least one point")
    if np.any(np.linalg.norm(phibar, axis=1) > 1.0 + _NORM_SLACK):
        raise ValueError(
            f"points lie outside the demonstration box (v_max = {v_max}): "
            "their normalised features have norm > 1"
        )
    return phibar


def _log_abs_det(phibar: NDArray[np.float64]) -> NDArray[np.float64]:
    """log sqrt(det((s/N) Phibar Phibar^T)) for feature rows ``phibar`` (..., N, s), N >= s.

    sqrt(det(Phibar Phibar^T)) is the product of Phibar's singular values, so summing
    their logs is a log-determinant like slogdet that neither overflows nor underflows
    for many features and, unlike the Gram matrix, does not square the rounding error of
    nearly dependent states. -inf for a singular set; leading axes are a stack of sets.
    """
    n_points, n_features = phibar.shape[-2:]
    singular_values = np.linalg.svd(phibar, compute_uv=False)
    with np.errstate(divide="ignore"):
        log_volume: NDArray[np.float64] = np.sum(np.log(singular_values), axis=-1) + (
            0.5 * n_features * math.log(n_features / n_points)
        )
    return log_volume


def abs_det_phibar(
    points: ArrayLike, v_max: float = 5.0, feature_map: FeatureMap | None = None
) -> float:
    """|det Phibar| of the demonstrated states, in [0, 1] (SPEC section 2).

    Phibar is the s x N matrix of normalised feature columns phibar(x_i). For N = s this
    is |det Phibar|; otherwise sqrt(det((s/N) Phibar Phibar^T)), which equals |det Phibar|
    for N = s and stays in [0, 1] because ||phibar|| <= 1 (AM-GM on the eigenvalues);
    fewer than s points cannot span the features and give 0. It is computed in logs
    (see ``_log_abs_det``) so that it neither overflows nor underflows for many features.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Demonstrated states (q, qd) inside the box |qd| <= v_max.
    v_max : float, default 5.0
        The box's velocity bound V, which also scales phibar.
    feature_map : FeatureMap, optional
        Defaults to :class:`PendulumFeatures`.

    Raises
    ------
    ValueError
        If a point's normalised features have norm > 1 (it lies outside the box, e.g.
        |qd| > v_max at sin q = +-1), or the input is malformed.
    """
    return volume_of_phibar(_normalised_features(points, v_max, feature_map))


def teaching_score(
    points: ArrayLike, v_max: float = 5.0, feature_map: FeatureMap | None = None
) -> float:
    """The teaching quality index s = 100 |det Phibar| of eq. score, in [0, 100].

    See :func:`abs_det_phibar` for the definition and for N != s.
    """
    return 100.0 * abs_det_phibar(points, v_max, feature_map)


def expected_teaching_risk(
    Phi: ArrayLike, sigma: float, lam: float, theta_star: ArrayLike
) -> float:
    """The exact expected teaching risk E[||theta~ - theta*||^2] of eq. trisk_mse.

    R = sigma^2 sum_i b_i / (b_i + lambda)^2 + lambda^2 theta*^T (Phi Phi^T + lambda I)^-2 theta*

    where b_i are the eigenvalues of Phi Phi^T (the non-zero ones coincide with those of
    Phi^T Phi used in the paper; zero ones add nothing), for ridge regression (eq.
    LipSolve) on actions u = Phi^T theta* + eps, eps ~ N(0, sigma^2 I). The first term is
    the variance, the second the squared bias of the regularised estimate.

    Parameters
    ----------
    Phi : array_like, shape (s, N)
        Raw feature matrix, one column per demonstrated state.
    sigma : float
        Standard deviation of the teacher's action noise.
    lam : float
        The ridge parameter lambda >= 0.
    theta_star : array_like, shape (s,)
    """
    phi = np.asarray(Phi, dtype=float)
    target = np.asarray(theta_star, dtype=float)
    if phi.ndim != 2 or target.shape != (phi.shape[0],):
        raise ValueError(
            f"Phi must be (s, N) and theta_star (s,), got {phi.shape} and {target.shape}"
        )
    if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(target))):
        raise ValueError("Phi and theta_star must be finite numbers")
    if not (math.isfinite(sigma) and sigma >= 0 and math.isfinite(lam) and lam >= 0):
        raise ValueError(f"sigma and lam must be finite and >= 0, got {sigma} and {lam}")
    gram = phi @ phi.T
    eigenvalues = np.clip(np.linalg.eigvalsh(gram), 0.0, None)
    if lam == 0 and np.any(eigenvalues <= 0):
        return math.inf
    variance = sigma**2 * float(np.sum(eigenvalues / (eigenvalues + lam) ** 2))
    shifted = np.linalg.solve(gram + lam * np.eye(phi.shape[0]), target)
    return variance + lam**2 * float(shifted @ shifted)


@dataclass(frozen=True)
class OptimalDemonstrations:
    """The machine teacher's best demonstration set ("gold standard") and its index.

    Attributes
    ----------
    points : ndarray, shape (N, 2)
    score : float
        Its teaching quality index, 100 |det Phibar|.
    """

    points: NDArray[np.float64]
    score: float


def optimal_demonstrations(
    n_points: int = 2,
    v_max: float = 5.0,
    q_range: tuple[float, float] = (-math.pi, math.pi),
    feature_map: FeatureMap | None = None,
    rng: np.random.Generator | int | None = None,
) -> OptimalDemonstrations:
    """The N points of the box q in q_range, qd in [-V, V] that maximise the index.

    Closed form for the pendulum features (exactly :class:`PendulumFeatures`) when
    q_range holds both -pi/2 and pi/2 and N is even: the corners (+-pi/2, +-V) have
    ||phibar|| = 1, and taking (pi/2, V) and (-pi/2, V) N/2 times each gives
    (2/N) Phibar Phibar^T = I, the Hadamard bound, so the index is 100. Otherwise a
    numeric search (differential evolution, then L-BFGS-B polishing) maximises
    log det((s/N) Phibar Phibar^T) over the box.

    Parameters
    ----------
    n_points : int, default 2
        N >= s.
    v_max : float, default 5.0
    q_range : (float, float), default (-pi, pi)
    feature_map : FeatureMap, optional
        Defaults to :class:`PendulumFeatures`.
    rng : numpy.random.Generator or int, optional
        Seed of the numeric search; None means seed 0, so the gold standard is
        reproducible.
    """
    fmap = PendulumFeatures() if feature_map is None else feature_map
    q_low, q_high = (float(q_range[0]), float(q_range[1]))
    if not (math.isfinite(q_low) and math.isfinite(q_high) and q_low < q_high):
        raise ValueError(f"q_range must be finite with low < high, got {q_range}")
    if not (math.isfinite(v_max) and v_max > 0):
        raise ValueError(f"v_max must be a finite number > 0, got {v_max}")
    if n_points < fmap.n_features:
        raise ValueError(
            f"n_points must be at least the number of features {fmap.n_features}, got {n_points}"
        )
    if (
        type(fmap) is PendulumFeatures
        and n_points % 2 == 0
        and q_low <= -math.pi / 2
        and q_high >= math.pi / 2
    ):
        points = np.tile([[math.pi / 2, v_max], [-math.pi / 2, v_max]], (n_points // 2, 1))
    else:
        points = _search_optimum(n_points, v_max, (q_low, q_high), fmap, rng)
    return OptimalDemonstrations(points=points, score=teaching_score(points, v_max, fmap))


def _search_optimum(
    n_points: int,
    v_max: float,
    q_range: tuple[float, float],
    fmap: FeatureMap,
    rng: np.random.Generator | int | None,
) -> NDArray[np.float64]:
    def negative_log_det(flat: NDArray[np.float64], /) -> NDArray[np.float64] | float:
        # Called with one candidate (2N,) or, vectorised, a population (2N, S).
        population = np.reshape(flat, (2 * n_points, -1)).T
        phibar = fmap.normalised(population.reshape(-1, 2), v_max)
        log_abs_det = _log_abs_det(phibar.reshape(population.shape[0], n_points, -1))
        # A finite penalty for singular sets keeps the search's arithmetic finite.
        value = np.where(np.isfinite(log_abs_det), -log_abs_det, 1e3)
        return value if np.ndim(flat) == 2 else float(value[0])

    # Imported here: scipy.optimize is slow to import and only this search needs it.
    from scipy.optimize import (  # type: ignore[import-untyped, unused-ignore]
        Bounds,
        differential_evolution,
    )

    lows = np.tile([q_range[0], -v_max], n_points)
    highs = np.tile([q_range[1], v_max], n_points)
    result = differential_evolution(
        # vectorized=True hands the objective a population and takes an array back, which
        # scipy-stubs' signature (one candidate, one float) does not describe.
        cast(Callable[[NDArray[np.float64]], float], negative_log_det),
        Bounds(lows, highs),
        rng=0 if rng is None else rng,
        tol=1e-3,
        polish=True,
        vectorized=True,
        updating="deferred",
    )
    return np.asarray(result.x, dtype=float).reshape(n_points, 2)


# --- the index for any robot (SPEC section 6) ------------------------------------------------

MULTISTART_STARTS = 32
"""Random starts of the local search for the machine teacher's optimum."""


@dataclass(frozen=True)
class MachineTeacherOptimum:
    """The machine teacher's best N via points in a domain, for one robot.

    Attributes
    ----------
    robot : str
    domain : Domain
    points : ndarray, shape (N, n), read-only
        Via-point states, rows in the robot's coordinates.
    volume : float
        sqrt(det G*) = sqrt(det((s/N) Phibar* Phibar*^T)) of these points, in (0, 1]; the
        index compares with it (:func:`d_efficiency`).
    """

    robot: str
    domain: Domain
    points: NDArray[np.float64]
    volume: float


def phibar_volume(robot: Robot, points: ArrayLike, domain: Domain) -> float:
    """sqrt(det((s/N) Phibar Phibar^T)) of via points inside ``domain``, in [0, 1].

    For the pendulum this is :func:`abs_det_phibar`; fewer than s points give 0.

    Raises
    ------
    ValueError
        If a point lies outside ``domain`` (the message says which and why).
    """
    return _volume_of_valid_points(robot, robot.validate_points(points, domain), domain)


def _volume_of_valid_points(robot: Robot, states: NDArray[np.float64], domain: Domain) -> float:
    # phibar_volume of points already validated.
    if states.shape[0] == 0:
        raise ValueError("a demonstration needs at least one point")
    return volume_of_phibar(robot.normalised_features(states, domain))


def volume_of_phibar(phibar: NDArray[np.float64]) -> float:
    """sqrt(det((s/N) Phibar Phibar^T)) of normalised feature rows ``phibar`` (N, s) that
    lie in the unit ball, capped at 1; 0 for N < s (:func:`phibar_volume` of their points)."""
    if phibar.shape[0] < phibar.shape[1]:
        return 0.0
    return min(1.0, math.exp(float(_log_abs_det(phibar))))


@lru_cache(maxsize=64)
def machine_teacher_optimum(
    robot_name: str, domain: Domain, n_points: int
) -> MachineTeacherOptimum:
    """The N points of ``domain`` that maximise sqrt(det((s/N) Phibar Phibar^T)), computed
    once per (robot, domain, N) and cached, so a server searches once per study.

    The robot's closed form when it has one (the pendulum's default box), else a seeded
    multistart local search (:data:`MULTISTART_STARTS` L-BFGS-B runs over the unit cube
    that the robot maps onto its domain), so the result is reproducible.

    Raises
    ------
    ValueError
        For N < s (N points cannot identify Theta) or a domain of other coordinates.
    """
    robot = get_robot(robot_name)
    if domain.names != robot.coordinate_names:
        raise ValueError(
            f"the {robot.name}'s domain must give {', '.join(robot.coordinate_names)}, "
            f"got {', '.join(domain.names)}"
        )
    if n_points < robot.n_features:
        raise ValueError(
            f"the {robot.name} needs at least s = {robot.n_features} via points to identify "
            f"Theta, got {n_points}"
        )
    closed_form = robot.closed_form_optimum(domain, n_points)
    if closed_form is None:
        points = _multistart_optimum(robot, domain, n_points)
        volume = math.exp(float(_log_abs_det(robot.normalised_features(points, domain))))
    else:
        points, volume = closed_form
    points = np.array(points, dtype=float)
    points.flags.writeable = False
    return MachineTeacherOptimum(robot.name, domain, points, min(1.0, volume))


def d_efficiency(
    volume: ArrayLike, optimum_volume: float, n_features: int
) -> NDArray[np.float64]:
    """The index for any robot (SPEC section 6): the D-efficiency of a demonstration.

    With N >= s via points, G = (s/N) Phibar Phibar^T (s x s) and G* the same of the
    machine teacher's optimal N points in the study's domain,

        score = 100 (det G / det G*)^(1/s) = 100 (sqrt(det G) / sqrt(det G*))^(2/s),

    the D-efficiency of optimum experimental design (Atkinson, Donev and Tobias, Optimum
    Experimental Designs, ch. 11): the determinant ratio per parameter, so that 100 means
    "as informative as the best demonstration" for every robot, s, N and domain. For s = 2
    the exponent 2/s is 1: the pendulum's score is 100 |det Phibar| / |det Phibar*|, and
    at the paper's box and N = 2 (|det Phibar*| = 1) the paper's 100 |det Phibar|. A
    monotone map of sqrt(det G), so every ordering of sets (Spearman's rho) is kept.

    Parameters
    ----------
    volume : array_like
        sqrt(det G) of one set or of many, each >= 0 (:func:`volume_of_phibar`; for N = s
        the raw |det Phibar|).
    optimum_volume : float
        sqrt(det G*) > 0 of the machine teacher's optimum
        (:attr:`MachineTeacherOptimum.volume`).
    n_features : int
        s, the number of features.

    Returns
    -------
    ndarray of float, the shape of ``volume``
        In [0, 100]; a set better than the numeric search's optimum is capped at 100.
    """
    ratio = np.asarray(volume, dtype=float) / optimum_volume
    index: NDArray[np.float64] = np.minimum(100.0, 100.0 * ratio ** (2.0 / n_features))
    return index


def teaching_index(robot: Robot, points: ArrayLike, domain: Domain) -> float:
    """The index for any robot and N >= s (SPEC section 6), in [0, 100]:

    100 (det G / det G*)^(1/s), G = (s/N) Phibar Phibar^T

    with G* that of the machine teacher's optimum of N points in ``domain``
    (:func:`d_efficiency`). For the pendulum's default box and N = 2, det G* = 1 and
    s = 2, so this is the paper's score 100 |det Phibar|.

    Raises
    ------
    ValueError
        For a point outside ``domain`` or N < s.
    """
    return demonstration_quality(robot, robot.validate_points(points, domain), domain).index


@dataclass(frozen=True)
class DemonstrationQuality:
    """What a submission stores about the quality of its via points.

    Attributes
    ----------
    phibar : ndarray, shape (N, s)
        The normalised feature rows phibar(x_i).
    volume : float
        sqrt(det((s/N) Phibar Phibar^T)), in [0, 1] (:func:`phibar_volume`): the raw
        |det Phibar| for N = s, stored and exported beside the index.
    index : float
        The index relative to the machine teacher's optimum, in [0, 100]
        (:func:`teaching_index`, :func:`d_efficiency`).
    """

    phibar: NDArray[np.float64]
    volume: float
    index: float


def box_demonstration_quality(
    points: ArrayLike, v_max: float = 5.0, feature_map: FeatureMap | None = None
) -> DemonstrationQuality:
    """Phibar, |det Phibar| and the index 100 |det Phibar| of a demonstration in the
    pendulum's box, Phibar computed once: the numbers of :func:`abs_det_phibar` and
    :func:`teaching_score`.

    Raises
    ------
    ValueError
        As :func:`abs_det_phibar`.
    """
    phibar = _normalised_features(points, v_max, feature_map)
    volume = volume_of_phibar(phibar)
    return DemonstrationQuality(phibar, volume, 100.0 * volume)


def demonstration_quality(
    robot: Robot, states: NDArray[np.float64], domain: Domain
) -> DemonstrationQuality:
    """Phibar, its volume and the index of via points that ``robot.validate_points``
    has already accepted in ``domain``, each computed once: the same numbers as
    :func:`phibar_volume` and :func:`teaching_index`, which a submission would otherwise
    pay for twice (validation, features and a singular value decomposition each).

    Raises
    ------
    ValueError
        For N < s (from :func:`machine_teacher_optimum`).
    """
    optimum = machine_teacher_optimum(robot.name, domain, states.shape[0])
    phibar = robot.normalised_features(states, domain)
    volume = volume_of_phibar(phibar)
    index = float(d_efficiency(volume, optimum.volume, robot.n_features))
    return DemonstrationQuality(phibar, volume, index)


def _multistart_optimum(robot: Robot, domain: Domain, n_points: int) -> NDArray[np.float64]:
    # Imported here: scipy.optimize is slow to import and only this search needs it.
    # scipy ships no type hints (unless scipy-stubs is installed).
    from scipy.optimize import minimize  # type: ignore[import-untyped, unused-ignore]

    n_coordinates = len(robot.coordinates)
    step = 1e-6

    def objective(flat: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        # -log sqrt(det(Phibar^T Phibar)) and its gradient: d/dPhibar = -Phibar G^-1. Each
        # point's features depend on that point only, so the chain rule needs one central
        # difference per coordinate for all points at once; the 2n + 1 variants of the set
        # go through the robot's maps in one call.
        u = np.clip(flat, 0.0, 1.0).reshape(n_points, n_coordinates)
        variants = np.repeat(u[None], 2 * n_coordinates + 1, axis=0)
        for k in range(n_coordinates):
            variants[2 * k + 1, :, k] = np.minimum(u[:, k] + step, 1.0)
            variants[2 * k + 2, :, k] = np.maximum(u[:, k] - step, 0.0)
        flat_variants = variants.reshape(-1, n_coordinates)
        phibars = robot.normalised_features(robot.from_unit_cube(flat_variants, domain), domain)
        phibars = phibars.reshape(2 * n_coordinates + 1, n_points, -1)
        phibar = phibars[0]
        gram = phibar.T @ phibar
        sign, log_det = np.linalg.slogdet(gram)
        if sign <= 0 or not math.isfinite(log_det):
            # A finite penalty for singular sets keeps the search's arithmetic finite.
            return 1e3, np.zeros_like(flat)
        weight = -phibar @ np.linalg.inv(gram)
        gradient = np.empty_like(u)
        for k in range(n_coordinates):
            spread = variants[2 * k + 1, :, k] - variants[2 * k + 2, :, k]
            slope = (phibars[2 * k + 1] - phibars[2 * k + 2]) / spread[:, None]
            gradient[:, k] = np.sum(weight * slope, axis=1)
        return -0.5 * float(log_det), gradient.ravel()

    rng = np.random.default_rng(np.random.SeedSequence([n_points, n_coordinates]))
    best_u, best_value = None, math.inf
    bounds = [(0.0, 1.0)] * (n_points * n_coordinates)
    for start in rng.uniform(size=(MULTISTART_STARTS, n_points * n_coordinates)):
        result = minimize(objective, start, jac=True, method="L-BFGS-B", bounds=bounds)
        if result.fun < best_value:
            best_u, best_value = result.x, float(result.fun)
    assert best_u is not None  # MULTISTART_STARTS >= 1
    return robot.from_unit_cube(np.clip(best_u, 0.0, 1.0).reshape(n_points, n_coordinates), domain)
