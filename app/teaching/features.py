"""Feature maps of linear-in-the-parameters (LiP) skill models.

A feature map turns states x into feature rows phi(x). The learner and the teaching
quality index only talk to the :class:`FeatureMap` protocol, so another LiP model (more
features, another robot) plugs in without touching either.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray


def as_states(X: ArrayLike, n_columns: int = 2) -> NDArray[np.float64]:
    """Validate states given as rows and return them as a float array of shape (N, n_columns).

    Raises
    ------
    ValueError
        If ``X`` is not two-dimensional with ``n_columns`` columns, or holds NaN or inf.
    """
    arr = np.asarray(X, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n_columns:
        raise ValueError(
            f"states must have shape (N, {n_columns}), one row per state, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("states must be finite numbers (found NaN or inf)")
    return arr


@runtime_checkable
class FeatureMap(Protocol):
    """What the learner and the index need from a feature map.

    ``normalised`` must return rows with Euclidean norm at most 1 on the demonstration
    box whose velocity bound is ``v_max``; the index then lies in [0, 100] (Hadamard).
    """

    @property
    def n_features(self) -> int:
        """The number of features s."""
        ...

    def transform(self, X: ArrayLike) -> NDArray[np.float64]:
        """Raw feature rows phi(x), shape (N, s)."""
        ...

    def normalised(self, X: ArrayLike, v_max: float) -> NDArray[np.float64]:
        """Normalised feature rows phibar(x), shape (N, s), norm <= 1 on the box."""
        ...


class PendulumFeatures:
    """The pendulum's features phi(x) = (sin q, qd) for states x = (q, qd).

    With theta = (k, d) the skill model u = theta^T phi(x) = k sin q + d qd (eq.
    LiPSkillModel) holds both the gravity term and the damping of the closed loop.
    """

    @property
    def n_features(self) -> int:
        return 2

    def transform(self, X: ArrayLike) -> NDArray[np.float64]:
        """Return phi(x) = (sin q, qd) for each row x = (q, qd) of ``X``.

        Parameters
        ----------
        X : array_like, shape (N, 2)

        Returns
        -------
        ndarray, shape (N, 2)
        """
        states = as_states(X)
        return np.column_stack((np.sin(states[:, 0]), states[:, 1]))

    def normalised(self, X: ArrayLike, v_max: float) -> NDArray[np.float64]:
        """Return phibar(x) = (sin q, qd / V) / sqrt(2) with V = ``v_max``.

        On the box q in [-pi, pi], qd in [-V, V] every row has norm <= 1, with equality
        exactly at the corners (+-pi/2, +-V) (SPEC section 2).

        Raises
        ------
        ValueError
            If ``v_max`` is not a finite positive number.
        """
        if not (np.isfinite(v_max) and v_max > 0):
            raise ValueError(f"v_max must be a finite number > 0, got {v_max}")
        states = as_states(X)
        phibar: NDArray[np.float64] = np.column_stack(
            (np.sin(states[:, 0]), states[:, 1] / v_max)
        ) / np.sqrt(2.0)
        return phibar
