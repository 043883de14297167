"""The robot and the skills of a study file, checked against the science core at load.

A study names its robot (``robot = "arm"``; the pendulum by default) and its skills: a
built-in one by name (``skills = ["A1", "A2"]``, or a ``[[skills]]`` table with only its
``name``) or one of its own, a ``[[skills]]`` table with

- ``name`` and an optional one-line ``description`` (for the experimenter's pages),
- ``theta``: Theta* row by row (``[[k, d]]`` or ``[k, d]`` for the pendulum, two rows of five
  for the arm),
- ``start``: the start state by coordinate name (``{q = 1.2, qd = 0.0}``; the robot's own
  start by default) and ``duration`` in seconds (the robot's by default),
- ``robot``: the study's robot when left out (another is refused).

The tables are read by pydantic (:class:`SkillTable`); whether a skill fits its robot (the
shape of Theta*, a start the robot can take, N >= s, a domain it can reach) is asked of
:mod:`app.teaching` in :func:`robot_problems`, so that reading a study file loads numpy only
when it is checked.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING, Annotated

from pydantic import BaseModel, ConfigDict, Field

if TYPE_CHECKING:
    from app.teaching import Domain, Robot, Skill

SkillName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")]
FiniteNumber = Annotated[float, Field(allow_inf_nan=False)]
DEFAULT_ROBOT = "pendulum"


class SkillTable(BaseModel):
    """One ``[[skills]]`` table: a built-in skill by ``name``, or a skill of the study's own."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: SkillName
    description: str | None = Field(default=None, max_length=200)
    robot: str | None = None
    theta: tuple[tuple[FiniteNumber, ...], ...] | tuple[FiniteNumber, ...] | None = None
    start: dict[str, FiniteNumber] | None = None
    duration: FiniteNumber | None = Field(default=None, gt=0.0, le=600.0)

    @property
    def defines(self) -> bool:
        """Whether the table defines a skill (anything beside its name)."""
        return any(
            value is not None
            for value in (self.description, self.robot, self.theta, self.start, self.duration)
        )

    def theta_rows(self) -> tuple[tuple[float, ...], ...]:
        """Theta* as rows (a single row may be written without the outer brackets)."""
        theta = self.theta or ()
        if theta and not isinstance(theta[0], tuple):
            return (tuple(float(v) for v in theta),)
        return tuple(tuple(row) for row in theta)


Problem = tuple[tuple[int | str, ...], str]
"""Where in the study file (a pydantic-style location) and what is wrong."""


def build_skill(table: SkillTable, robot_name: str) -> Skill:
    """The :class:`~app.teaching.Skill` a table defines for the study's ``robot_name``.

    Raises
    ------
    ValueError
        With the location (``loc`` attribute) of the key at fault.
    """
    from app.teaching import Skill, get_robot

    robot = get_robot(table.robot or robot_name)
    rows = table.theta_rows()
    shape = (len(rows), len(rows[0]) if rows else 0)
    if any(len(row) != shape[1] for row in rows) or shape != robot.theta_shape:
        written = shape if all(len(row) == shape[1] for row in rows) else "ragged rows"
        raise LocatedError(
            ("theta",),
            f"Theta* of the {robot.name} has shape {robot.theta_shape} "
            f"({robot.n_outputs} row(s) of {robot.n_features}), got {written}",
        )
    start = robot.default_x0
    if table.start is not None:
        names = robot.coordinate_names
        if set(table.start) != set(names):
            raise LocatedError(
                ("start",),
                f"the {robot.name}'s start state gives {', '.join(names)}, got "
                f"{', '.join(table.start) or 'nothing'}",
            )
        start = tuple(table.start[name] for name in names)
    try:
        return Skill(
            name=table.name,
            theta_star=tuple(v for row in rows for v in row),
            x0=start,
            duration=robot.duration if table.duration is None else table.duration,
            description=table.description or "",
            robot=robot.name,
        )
    except ValueError as exc:
        raise LocatedError(("start",), str(exc).removeprefix(f"skill {table.name!r}: ")) from None


class LocatedError(ValueError):
    """A problem of a skill table at ``loc`` within it."""

    def __init__(self, loc: tuple[int | str, ...], message: str) -> None:
        super().__init__(message)
        self.loc = loc


def domain_of(robot: Robot, v_max: float, bounds: Mapping[str, tuple[float, float]]) -> Domain:
    """The robot's domain with the velocity bound ``v_max``, each coordinate of ``bounds``
    taking the interval given there instead."""
    from app.teaching import Domain

    default = robot.domain(v_max)
    given = {**default.bounds(), **bounds}
    return Domain(
        names=default.names,
        low=tuple(float(given[name][0]) for name in default.names),
        high=tuple(float(given[name][1]) for name in default.names),
        max_reach=default.max_reach,
    )


def default_velocity_bound(robot_name: str) -> float:
    """The robot's own bound V on its velocities (the coordinates in a unit per second)."""
    from app.teaching import get_robot

    robot = get_robot(robot_name)
    domain = robot.domain()
    return max(
        max(abs(low), abs(high))
        for coordinate, low, high in zip(robot.coordinates, domain.low, domain.high, strict=True)
        if coordinate.unit.endswith("/s")
    )


def domain_problems(
    robot: Robot, v_max: float, bounds: Mapping[str, tuple[float, float]]
) -> Iterator[Problem]:
    """Why the study's ``domain`` table (``bounds``) is not one the robot can reach."""
    names = robot.coordinate_names
    if robot.name == DEFAULT_ROBOT and bounds:
        # The paper's score is 100 |det Phibar| of the box q in [-pi, pi], qd in [-V, V]; a
        # narrower box would need another optimum, so the pendulum keeps its box.
        yield (
            ("domain", next(iter(bounds))),
            ("the pendulum's box is q in [-pi, pi] and qd in [-v_max, v_max]: set v_max"),
        )
        return
    for name, (low, high) in bounds.items():
        if name not in names:
            yield (
                ("domain", name),
                (f"not a coordinate of the {robot.name} (its coordinates: {', '.join(names)})"),
            )
            return
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            yield ("domain", name), f"needs [min, max] with min < max, got [{low}, {high}]"
            return
    domain = domain_of(robot, v_max, bounds)
    problem = robot.domain_problem(domain)
    if problem is not None:
        coordinate, message = problem
        yield ("domain", coordinate), message
