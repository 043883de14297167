"""Demonstrations given as actions at given states (SPEC section 7, ``demonstration =
"actions"``).

The study file lists the given states x_1..x_N; at each the participant sets an action a_i
(the pendulum's torque u, |u| <= u_max; the arm's force F = (fx, fy), |F| <= F_max, the
Euclidean norm). The learner gets exactly these actions, with no noise added, and fits
Theta~ by the same ridge regression as in states mode (eq. LipSolve) with the actions as
its targets. Actions are rows of shape (N, m), m the robot's outputs (1 for the pendulum).

Everything here is pure numpy and raises ValueError with a sentence a server can hand back
as a 422 (:class:`InvalidActions` also names the action at fault).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.teaching.learner import RidgeLearner
from app.teaching.metrics import l2_error
from app.teaching.pendulum import target_rollout
from app.teaching.quality import volume_of_phibar
from app.teaching.robots.base import Domain, Robot
from app.teaching.skills import Skill

BOUND_SLACK = 1e-9
"""Rounding allowance on |a| <= bound: an arrow dragged to the edge of its disc gives
(F_max cos t, F_max sin t), whose norm may exceed F_max in the last bit."""


class InvalidActions(ValueError):
    """Actions that cannot be taught: the wrong number or shape, not finite, or beyond the
    bound.

    Attributes
    ----------
    index : int or None
        The 0-based index of the action (and of its given state) at fault; None when the
        set as a whole is (its count or shape).
    """

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index


def optimal_actions(skill: Skill, states: ArrayLike) -> NDArray[np.float64]:
    """The skill's own actions a*(x_i) = Theta* phi(x_i) at the via-point states ``states``.

    Parameters
    ----------
    skill : Skill
    states : array_like, shape (N, n)
        States in the robot's coordinates ((q, qd) for the pendulum, (px, py, pxd, pyd) for
        the arm).

    Returns
    -------
    ndarray, shape (N, m)
        One row per state: (u,) = k sin q + d qd for the pendulum, (fx, fy) for the arm.
    """
    features = skill.robot_model.features(states)
    actions: NDArray[np.float64] = features @ skill.theta_star_matrix.T
    return actions


def optimal_action(skill: Skill, state: ArrayLike) -> float | tuple[float, ...]:
    """Theta* phi(x) at one state: a float (the torque u) for a one-output robot, else a
    tuple of its components ((fx, fy) for the arm).

    Raises
    ------
    ValueError
        For a state that is not one row of finite numbers in the robot's coordinates.
    """
    row = optimal_actions(skill, skill.robot_model.as_states(state, rows=1))[0]
    if row.size == 1:
        return float(row[0])
    return tuple(float(value) for value in row)


def action_norms(actions: ArrayLike) -> NDArray[np.float64]:
    """|a_i|, the Euclidean norm of each row of ``actions`` (N, m): |u| for a torque."""
    arr = np.asarray(actions, dtype=float)
    # The sum of squares directly: np.linalg.norm's generality costs a submission more.
    norms: NDArray[np.float64] = np.sqrt(np.add.reduce(arr * arr, axis=1))
    return norms


def validate_actions(
    robot: Robot, actions: ArrayLike, n_states: int, bound: float
) -> NDArray[np.float64]:
    """Return ``actions`` as an (N, m) array of finite actions with |a_i| <= ``bound``.

    A one-output robot (the pendulum) also takes the torques as a flat (N,) list.

    Parameters
    ----------
    robot : Robot
    actions : array_like, shape (N, m) or (N,) for m = 1
    n_states : int
        N, the number of given states: one action per state.
    bound : float
        The largest |a| (u_max or F_max), finite and > 0.

    Raises
    ------
    InvalidActions
        Naming the action at fault (1-based in the message, 0-based in ``index``) and, for
        one beyond the bound, by how much.
    ValueError
        For a bound that is not a finite number > 0.
    """
    if not (math.isfinite(bound) and bound > 0):
        raise ValueError(f"{robot.action_bound_key} must be a finite number > 0, got {bound}")
    try:
        arr = np.asarray(actions, dtype=float)
    except (TypeError, ValueError):
        raise InvalidActions(
            f"actions must be numbers, one {_action_shape_name(robot)} per given state"
        ) from None
    if robot.n_outputs == 1 and arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != robot.n_outputs:
        raise InvalidActions(
            f"an action of the {robot.name} is {_action_shape_name(robot)}; "
            f"got an array of shape {arr.shape}"
        )
    if arr.shape[0] != n_states:
        raise InvalidActions(
            f"expected {n_states} actions, one per given state, got {arr.shape[0]}"
        )
    # Checked for the whole set at once; only a refusal looks for the first at fault.
    if not np.isfinite(arr).all():
        index = int(np.argmin(np.isfinite(arr).all(axis=1)))
        raise InvalidActions(f"action {index + 1} is not a finite number", index)
    norms = action_norms(arr)
    if norms.max(initial=0.0) > bound + BOUND_SLACK:
        index = int(np.argmax(norms > bound + BOUND_SLACK))
        norm = float(norms[index])
        raise InvalidActions(
            f"action {index + 1}: |{robot.action_symbol}| = {norm:.6g} {robot.action_unit} "
            f"exceeds {robot.action_bound_key} = {bound:.6g} by {norm - bound:.3g}",
            index,
        )
    return arr


def _action_shape_name(robot: Robot) -> str:
    if robot.n_outputs == 1:
        return f"one number ({robot.action_names[0]})"
    return f"{robot.n_outputs} numbers ({', '.join(robot.action_names)})"


def clip_actions(actions: ArrayLike, bound: float) -> NDArray[np.float64]:
    """Each row of ``actions`` (N, m) pulled back along its ray onto |a| <= ``bound``.

    a stays as it is where |a| <= bound and becomes bound a / |a| elsewhere, so the result
    always passes :func:`validate_actions` without its slack: a torque beyond u_max becomes
    +-u_max exactly, a force is then shortened by the last bits that rounding may add.
    """
    arr = np.array(actions, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"actions must have shape (N, m), got {arr.shape}")
    if arr.shape[1] == 1:
        clipped: NDArray[np.float64] = np.clip(arr, -bound, bound)
        return clipped
    norms = action_norms(arr)
    beyond = norms > bound
    arr[beyond] *= (bound / norms[beyond])[:, None]
    # bound * a / |a| may land an ulp or two outside; step it in until it is not.
    while np.any(over := action_norms(arr) > bound):
        arr[over] *= 1.0 - 2.0**-52
    return arr


def learn_from_actions(
    robot: Robot, states: ArrayLike, actions: ArrayLike, lam: float = 1e-6
) -> NDArray[np.float64]:
    """Theta~ from the participant's own actions: ridge for each output row,

    Theta~ = U Phi^T (Phi Phi^T + lambda I)^-1,

    Phi the s x N features of the given states, U the m x N actions exactly as set (no
    noise is added, SPEC section 7). The same :class:`RidgeLearner` as in states mode,
    whose targets there are Theta* phi(x_i) + eps_i.

    Parameters
    ----------
    robot : Robot
    states : array_like, shape (N, n)
    actions : array_like, shape (N, m)
        Already validated (:func:`validate_actions`).
    lam : float, default 1e-6

    Returns
    -------
    ndarray, shape (m, s)
    """
    features = robot.features(states)
    targets = np.asarray(actions, dtype=float)
    if targets.shape != (features.shape[0], robot.n_outputs):
        raise ValueError(
            f"actions must have shape {(features.shape[0], robot.n_outputs)}, one row per "
            f"state, got {targets.shape}"
        )
    theta: NDArray[np.float64] = RidgeLearner(lam=lam).fit(features, targets).coef_
    return theta


def action_error(actions: ArrayLike, optimal: ArrayLike) -> float:
    """The action error of SPEC section 7:

    (1/N) sum_i |a_i - a*_i| / max_i |a*_i|,

    the mean distance of the actions from the optimal ones Theta* phi(x_i) relative to the
    largest optimal action among the given states (Euclidean norms: |u| for a torque, the
    force's length for the arm). 0 for the optimal actions; dimensionless.

    Parameters
    ----------
    actions, optimal : array_like, shape (N, m)

    Raises
    ------
    ValueError
        For shapes that differ, or when every optimal action is zero (given states all at
        the skill's equilibrium leave the error undefined).
    """
    given = np.asarray(actions, dtype=float)
    best = np.asarray(optimal, dtype=float)
    if given.shape != best.shape or given.ndim != 2 or given.shape[0] == 0:
        raise ValueError(
            f"actions and optimal actions must have the same shape (N, m), N >= 1, got "
            f"{given.shape} and {best.shape}"
        )
    largest = float(action_norms(best).max())
    if largest == 0.0:
        raise ValueError(
            "the action error is undefined: the optimal action is zero at every given state"
        )
    return float(action_norms(given - best).sum()) / float(given.shape[0]) / largest


@dataclass(frozen=True)
class ActionDemonstrationResult:
    """Everything stored about one demonstration of actions (plain Python values, finite).

    The fields it shares with :class:`~app.teaching.demonstration.DemonstrationResult` mean
    what they mean there, of the given states and the learnt Theta~.

    Attributes
    ----------
    phi, phibar : list of list of float, shape (s, N)
        Raw and normalised features of the given states, one column per state.
    abs_det_phibar : float
        sqrt(det((s/N) Phibar Phibar^T)) of the given states, in [0, 1]: |det Phibar| for
        N = s. Defined, but the study chose the states, so it measures no participant.
    theta : tuple of float
        Theta~ row by row: (k, d) for the pendulum, 10 numbers for the arm.
    theta_shape : tuple of int
        (2,) for the pendulum (as in states mode), (2, 5) for the arm.
    e_rmse, e_l2 : float
        Behaviour and model errors against the skill (E_l2 the Frobenius norm).
    diverged : bool
        Whether the learnt rollout hit the divergence rule.
    actions : list of list of float, shape (N, m)
        The actions as taught (what the participant set).
    optimal_actions : list of list of float, shape (N, m)
        Theta* phi(x_i) at each given state.
    action_error : float
        :func:`action_error` of the actions.

    There is no index (``score``): no feedback shows it in this mode, and relative to the
    machine teacher's optimum it would cost a search of the optimum for N given states.
    """

    phi: list[list[float]]
    phibar: list[list[float]]
    abs_det_phibar: float
    theta: tuple[float, ...]
    theta_shape: tuple[int, ...]
    e_rmse: float
    e_l2: float
    diverged: bool
    actions: list[list[float]]
    optimal_actions: list[list[float]]
    action_error: float


def evaluate_actions(
    skill: Skill,
    given_states: ArrayLike,
    actions: ArrayLike,
    *,
    bound: float,
    domain: Domain | None = None,
    lam: float = 1e-6,
) -> ActionDemonstrationResult:
    """Teach ``skill`` with the participant's ``actions`` at ``given_states``: what an
    actions submission stores.

    Validates the states (inside ``domain``) and the actions (one per state, finite,
    |a_i| <= ``bound``); fits Theta~ = U Phi^T (Phi Phi^T + lambda I)^-1 on the actions as
    set (:func:`learn_from_actions`); rolls Theta~ out from the skill's start state against
    its target rollout (E_RMSE, eq. rmse); E_l2 = ||Theta~ - Theta*|| (Frobenius); the
    action error (:func:`action_error`); and Phibar of the given states with
    sqrt(det((s/N) Phibar Phibar^T)). Deterministic: no random draw is made, so
    ``teachlab verify`` recomputes it from the stored values.

    Parameters
    ----------
    skill : Skill
    given_states : array_like, shape (N, n), N >= s
        The study's given states in the robot's coordinates.
    actions : array_like, shape (N, m) ((N,) torques for the pendulum)
    bound : float
        u_max or F_max, the largest |a|.
    domain : Domain, optional
        Where the given states lie (the study's domain); the robot's default when None.
    lam : float, default 1e-6

    Raises
    ------
    InvalidActions
        For actions of the wrong count or shape, not finite, or beyond ``bound``.
    ValueError
        For a given state outside ``domain``, fewer than s given states, or optimal actions
        that are zero at every given state.
    """
    robot = skill.robot_model
    region = robot.domain() if domain is None else domain
    states = robot.validate_points(given_states, region)
    if states.shape[0] < robot.n_features:
        raise ValueError(
            f"the {robot.name} needs at least s = {robot.n_features} given states, "
            f"got {states.shape[0]}"
        )
    taught = validate_actions(robot, actions, states.shape[0], bound)
    features = robot.features(states)
    theta_star = skill.theta_star_matrix
    optimal = features @ theta_star.T
    error = action_error(taught, optimal)  # before the rollout: it may refuse the states
    phibar = robot.normalised_features(states, region)
    theta = RidgeLearner(lam=lam).fit(features, taught).coef_
    e_rmse, diverged = robot.rollout_rmse(theta, target_rollout(skill))
    return ActionDemonstrationResult(
        phi=features.T.tolist(),
        phibar=phibar.T.tolist(),
        abs_det_phibar=volume_of_phibar(phibar),
        theta=tuple(theta.ravel().tolist()),
        # The pendulum's Theta~ is (k, d), as in states mode; another robot's keeps its rows.
        theta_shape=(robot.n_features,) if robot.n_outputs == 1 else theta.shape,
        e_rmse=e_rmse,
        e_l2=l2_error(theta, theta_star),
        diverged=diverged,
        actions=taught.tolist(),
        optimal_actions=optimal.tolist(),
        action_error=error,
    )
