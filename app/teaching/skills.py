"""Motor skills as data, and the registry a study configuration can extend.

A skill names its robot (``"pendulum"`` or ``"arm"``, see :mod:`app.teaching.robots`),
so a study file can define its own: the pendulum at another start angle, another reach
of the arm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from app.teaching.robots.base import Robot

GRAVITY = 9.81
"""Gravity g in m/s^2; with l = 1 m the gravity term of the closed loop is g/l = 9.81."""


@dataclass(frozen=True)
class Skill:
    """A target skill u = Theta* phi(x) of one robot, shown as a rollout from ``x0`` for
    ``duration`` s.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"S1"``.
    theta_star : tuple of float
        The target parameters Theta*, row by row: (k, d) for the pendulum, the 2 x 5 = 10
        entries of Theta* for the arm. The constructor also takes the rows themselves,
        ``((...), (...))``; :attr:`theta_star_matrix` gives the shape (outputs, s).
    x0 : tuple of float
        Start state of the rollouts that show and evaluate the skill, in the robot's
        via-point coordinates ((q, qd) for the pendulum, (px, py, pxd, pyd) for the arm).
    duration : float
        Length of those rollouts in seconds.
    description : str
        One line for people.
    robot : str
        The robot's name in :data:`app.teaching.robots.ROBOTS`.
    """

    name: str
    theta_star: tuple[float, ...]
    x0: tuple[float, ...] = (math.pi / 2, 0.0)
    duration: float = 3.0
    description: str = ""
    robot: str = "pendulum"

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a skill needs a non-empty name")
        robot = self.robot_model  # raises for an unknown robot
        rows: Sequence[object] = self.theta_star
        if rows and all(isinstance(row, Sequence) for row in rows):
            flat = tuple(float(v) for row in rows for v in row)  # type: ignore[attr-defined]
            if any(len(row) != robot.n_features for row in rows):  # type: ignore[arg-type]
                flat = ()  # reported below as the wrong shape
            object.__setattr__(self, "theta_star", flat)
        else:
            object.__setattr__(self, "theta_star", tuple(float(v) for v in self.theta_star))
        object.__setattr__(self, "x0", tuple(float(v) for v in self.x0))
        values = (*self.theta_star, *self.x0, self.duration)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"skill {self.name!r}: theta_star, x0 and duration must be finite")
        if len(self.theta_star) != robot.n_outputs * robot.n_features:
            raise ValueError(
                f"skill {self.name!r}: Theta* of the {robot.name} must have shape "
                f"{robot.theta_shape}"
            )
        names = ", ".join(robot.coordinate_names)
        if len(self.x0) != len(robot.coordinates):
            raise ValueError(f"skill {self.name!r}: x0 must be a state ({names})")
        if self.duration <= 0:
            raise ValueError(f"skill {self.name!r}: duration must be > 0, got {self.duration}")
        try:
            robot.to_robot_state(self.x0)
        except ValueError as exc:
            message = f"skill {self.name!r}: cannot start at x0 = {self.x0}: {exc}"
            raise ValueError(message) from None

    @property
    def robot_model(self) -> Robot:
        """The :class:`~app.teaching.robots.base.Robot` this skill is taught to."""
        # Imported here: the robots' modules import this one's users (the pendulum kernels).
        from app.teaching.robots.registry import get_robot

        try:
            return get_robot(self.robot)
        except KeyError as exc:
            raise ValueError(f"skill {self.name!r}: {exc.args[0]}") from None

    @property
    def theta_star_matrix(self) -> NDArray[np.float64]:
        """Theta* with shape (outputs, s): (1, 2) for the pendulum, (2, 5) for the arm."""
        robot = self.robot_model
        return np.asarray(self.theta_star, dtype=float).reshape(robot.theta_shape)


S1 = Skill(
    name="S1",
    theta_star=(GRAVITY, 0.0),
    description="undamped oscillation: the free pendulum qdd = -(g/l) sin q",
)
S2 = Skill(
    name="S2",
    theta_star=(GRAVITY, 2.0 * math.sqrt(GRAVITY)),
    description="rapid movement without overshoot: critical damping of the linearised loop",
)

A1 = Skill(
    name="A1",
    robot="arm",
    # Theta* row by row: [[-1, 0, -3, 0, 0.8], [0, -1, 0, -3, 1.2]] (SPEC section 6)
    theta_star=(-1.0, 0.0, -3.0, 0.0, 0.8, 0.0, -1.0, 0.0, -3.0, 1.2),
    x0=(0.2, 0.3, 0.0, 0.0),
    duration=10.0,
    description="slow reach: an overdamped pull of the end-effector to (0.8, 1.2)",
)
A2 = Skill(
    name="A2",
    robot="arm",
    # Theta* row by row: [[-3, 0, -1, 0, 3.6], [0, -3, 0, -1, 1.8]]
    theta_star=(-3.0, 0.0, -1.0, 0.0, 3.6, 0.0, -3.0, 0.0, -1.0, 1.8),
    x0=(0.2, 0.3, 0.0, 0.0),
    duration=10.0,
    description="fast reach with overshoot: an underdamped pull to (1.2, 0.6)",
)

_registry: dict[str, Skill] = {}
SKILLS: Mapping[str, Skill] = MappingProxyType(_registry)
"""Read-only view of the registered skills by name; extend it with :func:`register_skill`."""


def register_skill(skill: Skill) -> Skill:
    """Add ``skill`` to :data:`SKILLS` and return it.

    Registering the same definition twice is harmless; a different skill under a name
    already taken raises ``ValueError``, so a study file cannot silently redefine S1.
    """
    known = _registry.get(skill.name)
    if known is not None and known != skill:
        raise ValueError(f"a different skill named {skill.name!r} is already registered")
    _registry[skill.name] = skill
    return skill


def get_skill(name: str) -> Skill:
    """Return the registered skill called ``name``.

    Raises
    ------
    KeyError
        With a message naming the known skills.
    """
    try:
        return _registry[name]
    except KeyError:
        known = ", ".join(sorted(_registry)) or "none"
        raise KeyError(f"unknown skill {name!r}; known skills: {known}") from None


for _builtin in (S1, S2, A1, A2):
    register_skill(_builtin)
