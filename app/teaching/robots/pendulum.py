"""The paper's pendulum as a :class:`~app.teaching.robots.base.Robot`.

The maths and the compiled kernels stay in :mod:`app.teaching.pendulum` and
:mod:`app.teaching.features` (their numbers are the paper's study's); this class only
presents them through the robot interface.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.teaching import pendulum as kernels
from app.teaching.features import PendulumFeatures
from app.teaching.robots.base import Coordinate, Domain, Robot

DEFAULT_V_MAX = 5.0
"""The box's velocity bound V in rad/s (SPEC section 2)."""


class Pendulum(Robot):
    """The pendulum m l^2 qdd = -u, u = theta^T (sin q, qd), m = 1 kg, l = 1 m (SPEC section 1)."""

    name = "pendulum"
    coordinates = (
        Coordinate("q", "rad", "angle"),
        Coordinate("qd", "rad/s", "angular velocity"),
    )
    n_outputs = 1
    n_features = 2
    action_names = ("u",)
    action_symbol = "u"
    action_unit = "N m"
    action_bound_key = "u_max"
    default_x0 = (math.pi / 2, 0.0)
    duration = 3.0
    dt = kernels.DEFAULT_DT

    def __init__(self) -> None:
        self._features = PendulumFeatures()

    def domain(self, v_max: float | None = None) -> Domain:
        """q in [-pi, pi], qd in [-V, V] (V = 5 rad/s unless ``v_max`` is given)."""
        v = DEFAULT_V_MAX if v_max is None else float(v_max)
        return Domain(names=("q", "qd"), low=(-math.pi, -v), high=(math.pi, v))

    @staticmethod
    def velocity_bound(domain: Domain) -> float:
        """V, the largest |qd| of ``domain``, which also scales phibar."""
        return max(abs(domain.low[1]), abs(domain.high[1]))

    def features(self, X: ArrayLike) -> NDArray[np.float64]:
        """phi(x) = (sin q, qd)."""
        return self._features.transform(X)

    def normalised_features(self, X: ArrayLike, domain: Domain) -> NDArray[np.float64]:
        """phibar(x) = (sin q, qd / V) / sqrt(2)."""
        return self._features.normalised(X, self.velocity_bound(domain))

    def simulate(
        self,
        theta: ArrayLike,
        x0: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
    ) -> kernels.Rollout:
        return kernels.simulate_rollout(
            self.as_theta(theta)[0],
            self.default_x0 if x0 is None else x0,
            self.duration if duration is None else duration,
            self.dt if dt is None else dt,
        )

    def rollout_rmse(self, theta: ArrayLike, target: kernels.Rollout) -> tuple[float, bool]:
        return kernels.rollout_rmse(self.as_theta(theta)[0], target)

    def batch_rmse(
        self, thetas: ArrayLike, target: kernels.Rollout
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        arr = np.asarray(thetas, dtype=float)
        if arr.ndim == 3:
            if arr.shape[1:] != self.theta_shape:
                raise ValueError(f"thetas must have shape (M, 1, 2), got {arr.shape}")
            arr = arr[:, 0, :]
        return kernels.batch_rmse(arr, target)

    def closed_form_optimum(
        self, domain: Domain, n_points: int
    ) -> tuple[NDArray[np.float64], float] | None:
        """(pi/2, V) and (-pi/2, V), N/2 times each, when the box holds q = +-pi/2 and qd = V
        and N is even: every phibar has norm 1 and (2/N) Phibar Phibar^T = I, the Hadamard
        bound, so the maximum is exactly 1."""
        q_low, v_low = domain.low
        q_high, v_high = domain.high
        v = self.velocity_bound(domain)
        if n_points % 2 or q_low > -math.pi / 2 or q_high < math.pi / 2:
            return None
        speed = v if v_high >= v else -v
        if not v_low <= speed <= v_high:
            return None
        points = np.tile([[math.pi / 2, speed], [-math.pi / 2, speed]], (n_points // 2, 1))
        return points, 1.0

    def drawing(self) -> Mapping[str, Any]:
        return {
            "kind": "pendulum",
            "link_length": 1.0,
            "coordinates": [
                {"name": "q", "unit": "rad", "display_unit": "°", "display_scale": 180 / math.pi},
                {"name": "qd", "unit": "rad/s", "display_unit": "rad/s", "display_scale": 1.0},
            ],
        }
