"""Motor skills as data, and the registry a study configuration can extend."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

GRAVITY = 9.81
"""Gravity g in m/s^2; with l = 1 m the gravity term of the closed loop is g/l = 9.81."""


@dataclass(frozen=True)
class Skill:
    """A target skill u = theta*^T phi(x), shown as a rollout from ``x0`` for ``duration`` s.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"S1"``.
    theta_star : tuple of float
        The target parameters theta* (for the pendulum, (k, d)).
    x0 : tuple of float
        Start state (q, qd) of the rollouts that show and evaluate the skill.
    duration : float
        Length of those rollouts in seconds.
    description : str
        One line for people.
    """

    name: str
    theta_star: tuple[float, ...]
    x0: tuple[float, float] = (math.pi / 2, 0.0)
    duration: float = 3.0
    description: str = ""

    def __post_init__(self) -> None:
        values = (*self.theta_star, *self.x0, self.duration)
        if not self.name:
            raise ValueError("a skill needs a non-empty name")
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"skill {self.name!r}: theta_star, x0 and duration must be finite")
        if len(self.x0) != 2:
            raise ValueError(f"skill {self.name!r}: x0 must be a state (q, qd)")
        if self.duration <= 0:
            raise ValueError(f"skill {self.name!r}: duration must be > 0, got {self.duration}")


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


register_skill(S1)
register_skill(S2)
