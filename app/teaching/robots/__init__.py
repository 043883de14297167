"""The learner robots: one module per robot, the shared :class:`Robot` interface and the
registry (``get_robot("arm")``)."""

from app.teaching.robots.arm import TwoLinkArm, forward_kinematics, inverse_kinematics
from app.teaching.robots.base import Coordinate, Domain, Robot
from app.teaching.robots.pendulum import Pendulum
from app.teaching.robots.registry import ROBOTS, get_robot

__all__ = [
    "ROBOTS",
    "Coordinate",
    "Domain",
    "Pendulum",
    "Robot",
    "TwoLinkArm",
    "forward_kinematics",
    "get_robot",
    "inverse_kinematics",
]
