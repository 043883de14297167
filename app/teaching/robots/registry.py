"""The learner robots by name: the one place a new robot is added."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from app.teaching.robots.arm import TwoLinkArm
from app.teaching.robots.base import Robot
from app.teaching.robots.pendulum import Pendulum

_registry: dict[str, Robot] = {robot.name: robot for robot in (Pendulum(), TwoLinkArm())}
ROBOTS: Mapping[str, Robot] = MappingProxyType(_registry)
"""Read-only view of the robots by name (``"pendulum"``, ``"arm"``)."""


def get_robot(name: str) -> Robot:
    """Return the robot called ``name``.

    Raises
    ------
    KeyError
        With a message naming the known robots.
    """
    try:
        return _registry[name]
    except KeyError:
        known = ", ".join(sorted(_registry))
        raise KeyError(f"unknown robot {name!r}; known robots: {known}") from None
