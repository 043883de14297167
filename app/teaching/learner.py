"""The robot learner: ridge regression of a LiP skill model (eq. LipSolve)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


class NotFittedError(ValueError, AttributeError):
    """A learner was asked for what it learns before :meth:`RidgeLearner.fit`.

    A ValueError and an AttributeError, like scikit-learn's ``NotFittedError``.
    """


class RidgeLearner:
    """Ridge regression theta~ = (Phi Phi^T + lambda I)^-1 Phi u (eq. LipSolve).

    It minimises sum_i (theta^T phi_i - u_i)^2 / 2 + lambda ||theta||^2 / 2 (eq. LipLoss).
    Features are given as rows, F = Phi^T of shape (N, s), as in scikit-learn.

    Parameters
    ----------
    lam : float, default 1e-6
        The regularisation lambda >= 0 (the paper uses 1e-6).

    Attributes
    ----------
    coef_ : ndarray, shape (s,) or (m, s)
        The learnt theta~; one row per column of ``u`` when ``u`` has m columns. For a
        robot with m outputs (the arm's force, m = 2) ``u`` holds one column per output
        and ``coef_`` is Theta~ of shape (outputs, s): each row is the ridge solution of
        its output, Theta~ = U Phi^T (Phi Phi^T + lambda I)^-1 (SPEC section 6).
    n_features_in_ : int
        s, the number of features seen by :meth:`fit`.
    """

    coef_: NDArray[np.float64]
    n_features_in_: int

    def __init__(self, lam: float = 1e-6) -> None:
        self.lam = lam

    def fit(self, F: ArrayLike, u: ArrayLike) -> RidgeLearner:
        """Learn theta~ from feature rows ``F`` (N, s) and actions ``u`` (N,) or (N, m).

        Several action columns share one factorisation of Phi Phi^T + lambda I, which is
        how a study fits many noise draws on the same demonstrated states at once.

        Raises
        ------
        ValueError
            For mismatched shapes, NaN or inf, a negative lambda, or a singular system
            (lambda = 0 with fewer independent states than features).
        """
        if not (np.isfinite(self.lam) and self.lam >= 0):
            raise ValueError(f"lam must be a finite number >= 0, got {self.lam}")
        features = np.asarray(F, dtype=float)
        actions = np.asarray(u, dtype=float)
        if features.ndim != 2:
            raise ValueError(f"F must have shape (N, s), one row per state, got {features.shape}")
        if actions.ndim not in (1, 2) or actions.shape[0] != features.shape[0]:
            raise ValueError(
                f"u must have shape (N,) or (N, m) with N = {features.shape[0]} rows of F, "
                f"got {actions.shape}"
            )
        if not (np.isfinite(features).all() and np.isfinite(actions).all()):
            raise ValueError("F and u must be finite numbers (found NaN or inf)")
        gram = features.T @ features + self.lam * np.eye(features.shape[1])
        try:
            solution = np.linalg.solve(gram, features.T @ actions)
        except np.linalg.LinAlgError:
            raise ValueError(
                "Phi Phi^T + lambda I is singular: the states do not span the features"
            ) from None
        self.coef_ = solution.T
        self.n_features_in_ = features.shape[1]
        return self

    def predict(self, F: ArrayLike) -> NDArray[np.float64]:
        """Return the learnt actions F @ theta~ (shape (N,) or (N, m))."""
        if not hasattr(self, "coef_"):
            raise NotFittedError("this RidgeLearner is not fitted yet; call fit first")
        features = np.asarray(F, dtype=float)
        if features.ndim != 2 or features.shape[1] != self.coef_.shape[-1]:
            raise ValueError(f"F must have shape (N, {self.coef_.shape[-1]}), got {features.shape}")
        # np.asarray(F, dtype=float) is typed as an array of any dtype (numpy 2.x's stubs),
        # so its product with coef_ is too: the annotation states what it is.
        learnt: NDArray[np.float64] = features @ self.coef_.T
        return learnt


def ridge_stack(F: NDArray[np.float64], U: NDArray[np.float64], lam: float) -> NDArray[np.float64]:
    """Ridge regression of many demonstrations at once: Theta~_j for each set j.

    ``F`` (M, N, s) holds the feature rows of M demonstration sets and ``U`` (M, N, m)
    their actions; returns Theta~ of shape (M, m, s), each the solution
    (F_j^T F_j + lambda I)^-1 F_j^T U_j of :meth:`RidgeLearner.fit` (a study fits
    thousands of sets, so one batched solve instead of a Python loop).
    """
    if F.ndim != 3 or U.ndim != 3 or F.shape[:2] != U.shape[:2]:
        raise ValueError(f"F must be (M, N, s) and U (M, N, m), got {F.shape} and {U.shape}")
    if not (np.isfinite(lam) and lam >= 0):
        raise ValueError(f"lam must be a finite number >= 0, got {lam}")
    transposed = np.swapaxes(F, 1, 2)
    gram = transposed @ F + lam * np.eye(F.shape[2])
    return np.swapaxes(np.linalg.solve(gram, transposed @ U), 1, 2)
