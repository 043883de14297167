"""The arm's via point inputs on the participant pages: one range input per coordinate.

The positions px, py move in steps of POSITION_STEP metres and the velocities pxd, pyd in
steps of VELOCITY_STEP m/s; a drag on the drawing is rounded to the same steps in the
browser (static/js/arm-viapoints.js), so what is saved is always what the inputs show. The
bounds are the study's domain rounded inwards to whole steps, so that no position of an
input lies outside the box; the reach |p| <= reach is held by the page's script.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from app.teaching.robots.base import Domain

POSITION_STEP = 0.01
VELOCITY_STEP = 0.05
#: Where the via points of a trial start, at rest: on a quarter circle around the base at
#: this fraction of the reach, evenly apart, so that no handle of the drawing hides another.
SPREAD_RADIUS = 0.7
POSITIONS = ("px", "py")
VELOCITIES = ("pxd", "pyd")
# Enough to cancel the float noise of step multiples (0.05 * 3 = 0.15000000000000002).
_DECIMALS = 6


_ROUNDINGS: dict[str, Callable[[float], int]] = {
    "floor": math.floor,
    "ceil": math.ceil,
    "nearest": round,
}


def _multiple(value: float, step: float, rounding: str) -> float:
    """``value`` as a whole multiple of ``step``: the one below, above or nearest."""
    whole = _ROUNDINGS[rounding](round(value / step, _DECIMALS))
    return round(whole * step, _DECIMALS)


@dataclass(frozen=True)
class ArmInputs:
    """The inputs' bounds per coordinate (rounded inwards to their steps) and the reach."""

    bounds: Mapping[str, tuple[float, float]]
    reach: float
    position_step: float = POSITION_STEP
    velocity_step: float = VELOCITY_STEP

    @classmethod
    def of(cls, domain: Domain, reach: float) -> ArmInputs:
        box = domain.bounds()
        bounds = {}
        for name in (*POSITIONS, *VELOCITIES):
            step = POSITION_STEP if name in POSITIONS else VELOCITY_STEP
            low, high = box[name]
            bounds[name] = (_multiple(low, step, "ceil"), _multiple(high, step, "floor"))
        return cls(bounds=bounds, reach=min(reach, domain.max_reach or reach))

    def step(self, name: str) -> float:
        return self.position_step if name in POSITIONS else self.velocity_step

    def snap(self, name: str, value: float) -> float:
        """``value`` on ``name``'s input: its nearest step, inside its bounds."""
        low, high = self.bounds[name]
        return min(max(_multiple(value, self.step(name), "nearest"), low), high)


def spread_starts(inputs: ArmInputs, count: int) -> list[Mapping[str, float]]:
    """``count`` via points at rest, spread on a quarter circle around the base (point 1
    nearest the floor), on the inputs' steps and inside their box."""
    radius = SPREAD_RADIUS * inputs.reach
    starts: list[Mapping[str, float]] = []
    for index in range(count):
        angle = math.pi / 2 * (index + 0.5) / count
        starts.append(
            {
                "px": inputs.snap("px", radius * math.cos(angle)),
                "py": inputs.snap("py", radius * math.sin(angle)),
                "pxd": inputs.snap("pxd", 0.0),
                "pyd": inputs.snap("pyd", 0.0),
            }
        )
    return starts


@dataclass(frozen=True)
class ArmInputPosition:
    """Where one via point's inputs start: the saved draft, or the arm's start at rest."""

    index: int
    px: float
    py: float
    pxd: float
    pyd: float

    @classmethod
    def of(cls, index: int, point: Mapping[str, float], inputs: ArmInputs) -> ArmInputPosition:
        # The draft was set on these inputs, so rounding to their steps gives it back; a
        # point from elsewhere (the API) that rounding would carry past the reach is rounded
        # towards the base instead.
        snapped = {name: inputs.snap(name, point[name]) for name in (*POSITIONS, *VELOCITIES)}
        if math.hypot(snapped["px"], snapped["py"]) > inputs.reach:
            for name in POSITIONS:
                towards_base = math.copysign(
                    _multiple(abs(point[name]), inputs.position_step, "floor"), point[name]
                )
                snapped[name] = min(
                    max(towards_base, inputs.bounds[name][0]), inputs.bounds[name][1]
                )
        return cls(index=index, **snapped)

    def __getitem__(self, name: str) -> float:
        """The value of coordinate ``name`` (the template reads them by name)."""
        value: float = getattr(self, name)
        return value
