"""A short study over two visits, and a clock a test sets instead of waiting."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path

STUDY = """
skills = ["S1", "S2"]
points_per_trial = 2

[[phases]]
skill = "S1"

[[phases]]
skill = "S2"

[[sessions]]
phases = [2]
after_days = 7
window_days = 3
late = "{late}"
"""


def write_study(directory: Path, late: str = "allowed", extra: str = "") -> Path:
    path = directory / f"return-{late}.toml"
    path.write_text(STUDY.format(late=late) + extra, encoding="utf-8")
    return path


@dataclass
class SetClock:
    """The app's clock (``app.state.clock``): now is whatever the test last set."""

    now: datetime = field(default_factory=lambda: datetime(2027, 3, 1, 9, 0, tzinfo=UTC))

    def __call__(self) -> datetime:
        return self.now

    def advance(self, **delta: float) -> None:
        self.now += timedelta(**delta)
