"""Errors of a learnt skill: in behaviour (E_RMSE) and in the model (E_l2)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def rmse_error(target_states: ArrayLike, learnt_states: ArrayLike) -> float:
    """Behaviour error E_RMSE of eq. rmse.

    E_RMSE = (1/S) sum_{s=1}^{S} ||x_s - x^_s||, the mean Euclidean distance between the
    target states x_s and the learnt states x^_s over the S steps after the common start
    state x_0 (whose term is zero).

    Parameters
    ----------
    target_states, learnt_states : array_like, shape (S+1, n)
        Both rollouts, from the same start state, on the same time grid: (q, qd) for the
        pendulum, the task-space states (px, py, pxd, pyd) for the arm.

    Raises
    ------
    ValueError
        If the shapes differ or there is no step after the start.
    """
    target = np.asarray(target_states, dtype=float)
    learnt = np.asarray(learnt_states, dtype=float)
    if target.shape != learnt.shape or target.ndim != 2 or target.shape[0] < 2:
        raise ValueError(
            "target and learnt states must have the same shape (S+1, n) with S >= 1, "
            f"got {target.shape} and {learnt.shape}"
        )
    return float(np.mean(np.linalg.norm(target[1:] - learnt[1:], axis=1)))


def l2_error(theta: ArrayLike, theta_star: ArrayLike) -> float:
    """Model error E_l2 = ||theta~ - theta*|| of eq. l2norm: the Euclidean norm of the
    difference, the Frobenius norm for a Theta of shape (outputs, s) (the arm)."""
    learnt = np.asarray(theta, dtype=float)
    target = np.asarray(theta_star, dtype=float)
    if learnt.shape != target.shape:
        raise ValueError(f"theta has shape {learnt.shape}, theta_star {target.shape}")
    return float(np.linalg.norm(learnt - target))
