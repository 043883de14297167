"""What every learner robot provides: the :class:`Robot` base class and its :class:`Domain`.

A robot is a LiP learner (SPEC sections 1 and 6): a via point is a state x in the robot's
named coordinates (the pendulum's q, qd; the arm's px, py, pxd, pyd), its skill model is
u = Theta phi(x) with Theta of shape (outputs, s), and its closed loop is integrated by a
compiled RK4 kernel. Everything generic (the learner, the index, the machine teacher, the
demonstration evaluation, the studies) talks to this class only, so a third robot is one
module under ``app/teaching/robots/`` and one line in the registry.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.teaching.pendulum import DIVERGENCE_BOUND, Rollout

_EDGE_SLACK = 1e-9
"""Rounding allowance for a point on the domain's edge (a slider at its end, a search's
optimum on the boundary)."""


@dataclass(frozen=True)
class Coordinate:
    """One named coordinate of a via point.

    Attributes
    ----------
    name : str
        The API's key, e.g. ``"q"`` or ``"pxd"``.
    unit : str
        SI unit, e.g. ``"rad"`` or ``"m/s"``.
    label : str
        A short label for people, e.g. ``"angle"``.
    """

    name: str
    unit: str
    label: str


@dataclass(frozen=True)
class Domain:
    """Where via points may lie: a box, one interval per coordinate, and for a robot with a
    workspace the largest reach ``max_reach`` of its position (None when it has none).

    Frozen and hashable, so it can key the cache of the machine teacher's optimum.
    """

    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    max_reach: float | None = None

    def __post_init__(self) -> None:
        if not (len(self.names) == len(self.low) == len(self.high)) or not self.names:
            raise ValueError("a domain needs one (low, high) interval per coordinate")
        for name, lo, hi in zip(self.names, self.low, self.high, strict=True):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"domain of {name}: need finite low < high, got [{lo}, {hi}]")
        if self.max_reach is not None and not (
            math.isfinite(self.max_reach) and self.max_reach > 0
        ):
            raise ValueError(f"max_reach must be a finite number > 0, got {self.max_reach}")

    def bounds(self) -> dict[str, tuple[float, float]]:
        """Every coordinate's name mapped to its interval [low, high]."""
        return {n: (lo, hi) for n, lo, hi in zip(self.names, self.low, self.high, strict=True)}

    def box_violation(self, point: NDArray[np.float64]) -> str | None:
        """Why ``point`` lies outside the box, or None when it lies inside."""
        for name, value, lo, hi in zip(self.names, point, self.low, self.high, strict=True):
            if not (lo - _EDGE_SLACK <= value <= hi + _EDGE_SLACK):
                return f"{name} = {value:.6g} is outside [{lo:.6g}, {hi:.6g}]"
        return None


class Robot(ABC):
    """A LiP learner robot: features, domain, closed-loop dynamics and drawing.

    Subclasses set the class attributes and implement the abstract methods; the states a
    robot's public methods take and return are via-point states (rows in ``coordinates``
    order), whatever its own integration state is (the arm integrates in joint space).
    """

    name: str
    """The registry's key and the study file's ``robot = "..."``."""
    coordinates: tuple[Coordinate, ...]
    n_outputs: int
    """Rows of Theta: 1 for a torque, 2 for a planar force."""
    n_features: int
    """Columns s of Theta."""
    action_names: tuple[str, ...]
    """The API's keys of an action's components, one per output: ("u",) for the pendulum's
    torque, ("fx", "fy") for the arm's force."""
    action_symbol: str
    """The action's letter in messages and formulas: |u| <= u_max, |F| <= F_max."""
    action_unit: str
    """SI unit of an action: "N m" for a torque, "N" for a force."""
    action_bound_key: str
    """The study file's key of the bound on the action's Euclidean norm: "u_max" or "F_max"."""
    default_x0: tuple[float, ...]
    """Start state of its skills' rollouts, as a via-point state."""
    duration: float
    """Seconds of a skill's rollout."""
    dt: float
    """The RK4 step."""
    joint_angles: tuple[str, ...] = ()
    """Names of the joint angles, the first columns of a rollout's ``robot_states``, for a
    robot whose via-point coordinates are not its joints (the arm's q1, q2)."""
    decade_measures: tuple[str, ...] = ()
    """The measures (``abs_det_phibar``, ...) whose values on this robot span decades (the
    arm's |det Phibar|, 1e-4 to 0.17): the analysis report writes them to significant digits,
    every other measure to three decimals."""

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.coordinates)

    @property
    def theta_shape(self) -> tuple[int, int]:
        return (self.n_outputs, self.n_features)

    def named_action(self, values: ArrayLike) -> float | dict[str, float]:
        """An action (one value per output) as the API gives and takes it: the pendulum's
        torque as one number, the arm's force as ``{"fx": ..., "fy": ...}``."""
        components = [float(value) for value in np.ravel(values)]
        if len(self.action_names) == 1:
            return components[0]
        return dict(zip(self.action_names, components, strict=True))

    # --- the domain of a via point -------------------------------------------------------

    @abstractmethod
    def domain(self, v_max: float | None = None) -> Domain:
        """The default domain, with the velocity bound ``v_max`` when given."""

    def violation(self, point: ArrayLike, domain: Domain) -> str | None:
        """Why one via point lies outside ``domain`` (a sentence), or None when it lies inside.

        The base class checks the box; a robot with a workspace adds its reach.
        """
        return domain.box_violation(self.as_states(point, rows=1)[0])

    def contains(self, points: ArrayLike, domain: Domain) -> NDArray[np.bool_]:
        """Whether each row of ``points`` lies in ``domain``."""
        states = self.as_states(points)
        return np.array([self.violation(row, domain) is None for row in states], dtype=bool)

    def validate_points(self, points: ArrayLike, domain: Domain) -> NDArray[np.float64]:
        """Return ``points`` as an (N, n) array, or raise ValueError saying which point lies
        outside ``domain`` and why."""
        states = self.as_states(points)
        for index, row in enumerate(states):
            reason = self.violation(row, domain)
            if reason is not None:
                raise ValueError(f"point {index + 1} is outside the domain: {reason}")
        return states

    def domain_problem(self, domain: Domain) -> tuple[str, str] | None:
        """Why the robot cannot reach (part of) ``domain``: the coordinate at fault and a
        sentence; None when every coordinate's interval is one it can take. The base class
        takes any box."""
        return None

    def from_unit_cube(self, u: NDArray[np.float64], domain: Domain) -> NDArray[np.float64]:
        """A continuous map from [0, 1]^n onto ``domain`` (rows to rows), for the search of the
        machine teacher's optimum. The base class maps onto the box."""
        low = np.asarray(domain.low)
        points: NDArray[np.float64] = low + u * (np.asarray(domain.high) - low)
        return points

    def sample_domain(
        self, rng: np.random.Generator, n_points: int, domain: Domain
    ) -> NDArray[np.float64]:
        """``n_points`` via points drawn uniformly from ``domain`` (rejection from its box)."""
        low, high = np.asarray(domain.low), np.asarray(domain.high)
        accepted: list[NDArray[np.float64]] = []
        count = 0
        while count < n_points:
            batch = rng.uniform(low, high, size=(max(2 * (n_points - count), 16), low.size))
            inside = batch[self.contains(batch, domain)]
            accepted.append(inside)
            count += inside.shape[0]
        return np.concatenate(accepted)[:n_points]

    # --- features ---------------------------------------------------------------------

    def as_states(self, X: ArrayLike, rows: int | None = None) -> NDArray[np.float64]:
        """Validate via-point states given as rows (N, n) of finite numbers."""
        n = len(self.coordinates)
        arr = np.asarray(X, dtype=float)
        if arr.ndim == 1 and rows == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != n:
            names = ", ".join(self.coordinate_names)
            raise ValueError(f"states must have shape (N, {n}), rows ({names}), got {arr.shape}")
        if rows is not None and arr.shape[0] != rows:
            raise ValueError(f"expected {rows} state(s), got {arr.shape[0]}")
        if not np.isfinite(arr).all():
            raise ValueError("states must be finite numbers (found NaN or inf)")
        return arr

    def to_robot_state(self, x: ArrayLike) -> NDArray[np.float64]:
        """The robot's own integration state of one via-point state (the identity here; the
        arm's joint state). Raises ValueError for a state the robot cannot take."""
        state = self.as_states(x, rows=1)[0]
        if not np.all(np.abs(state) <= DIVERGENCE_BOUND):
            raise ValueError(f"a start state must have every |coordinate| <= {DIVERGENCE_BOUND:g}")
        robot_state: NDArray[np.float64] = state
        return robot_state

    def to_via_states(self, robot_states: ArrayLike) -> NDArray[np.float64]:
        """Via-point states of the robot's own states, rows to rows (the identity here)."""
        return self.as_states(robot_states)

    @abstractmethod
    def features(self, X: ArrayLike) -> NDArray[np.float64]:
        """Raw feature rows phi(x), shape (N, s)."""

    @abstractmethod
    def normalised_features(self, X: ArrayLike, domain: Domain) -> NDArray[np.float64]:
        """Normalised feature rows phibar(x), shape (N, s), with norm <= 1 on ``domain``."""

    # --- dynamics -----------------------------------------------------------------------

    def as_theta(self, theta: ArrayLike) -> NDArray[np.float64]:
        """Validate Theta: finite, of shape (outputs, s) (a one-output robot also takes (s,)).

        Returns it with shape (outputs, s).
        """
        arr = np.asarray(theta, dtype=float)
        if self.n_outputs == 1 and arr.shape == (self.n_features,):
            arr = arr[None, :]
        if arr.shape != self.theta_shape or not np.isfinite(arr).all():
            raise ValueError(
                f"Theta of the {self.name} must be finite numbers of shape {self.theta_shape}, "
                f"got shape {arr.shape}"
            )
        return arr

    @abstractmethod
    def simulate(
        self,
        theta: ArrayLike,
        x0: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
    ) -> Rollout:
        """Roll out the closed loop of Theta from the via-point state ``x0`` (default
        :attr:`default_x0`) for ``duration`` s with RK4 steps ``dt``; the states of the
        rollout are via-point states, and the divergence rule of SPEC section 1 applies."""

    @abstractmethod
    def rollout_rmse(self, theta: ArrayLike, target: Rollout) -> tuple[float, bool]:
        """E_RMSE of one controller against ``target`` (from its start, on its grid), and
        whether it diverged; the learnt states are not stored."""

    @abstractmethod
    def batch_rmse(
        self, thetas: ArrayLike, target: Rollout
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """E_RMSE and the diverged flag of many controllers (M, outputs, s) against ``target``,
        in parallel; the same numbers as :meth:`rollout_rmse` one by one."""

    # --- the machine teacher and the browser -------------------------------------------------

    def closed_form_optimum(
        self, domain: Domain, n_points: int
    ) -> tuple[NDArray[np.float64], float] | None:
        """The N points of ``domain`` that maximise sqrt(det((s/N) Phibar Phibar^T)) and that
        maximum, when known in closed form; else None (then a numeric search finds them)."""
        return None

    @abstractmethod
    def drawing(self) -> Mapping[str, Any]:
        """A JSON-able description of what the browser needs to draw the robot and its via
        points: its kind, body sizes, and every coordinate's unit and display scale."""

    def describe(self, domain: Domain) -> dict[str, Any]:
        """Everything a page needs to draw the robot and let a participant set its via points
        in ``domain``, JSON-able: :meth:`drawing` with every coordinate's name, unit, label,
        display unit and scale and range, and the rollouts' duration and step."""
        body = dict(self.drawing())
        display = {row["name"]: row for row in body.pop("coordinates", [])}
        bounds = domain.bounds()
        coordinates = [
            {
                "name": c.name,
                "unit": c.unit,
                "label": c.label,
                "range": list(bounds[c.name]),
                **{k: v for k, v in display.get(c.name, {}).items() if k != "name"},
            }
            for c in self.coordinates
        ]
        return {
            "robot": self.name,
            "n_outputs": self.n_outputs,
            "n_features": self.n_features,
            "duration": self.duration,
            "dt": self.dt,
            "max_reach": domain.max_reach,
            **body,
            "coordinates": coordinates,
        }
