"""Sample size, mean and sd of some values: the descriptive numbers of every table."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

#: Numbers as the callers have them: a list from the records or an array already filtered.
Values = Sequence[float] | npt.NDArray[np.float64]


def finite_or_none(value: float | npt.NDArray[np.float64]) -> float | None:
    """``value`` as a float, or None where it is NaN or infinite (undefined for the data)."""
    # An array here is scipy's 0-d result for 1-d samples (some stubs type it as an array).
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class Summary:
    """Sample size, mean and sample standard deviation (ddof = 1) of some values."""

    n: int
    mean: float | None
    sd: float | None


def summarise(values: Values) -> Summary:
    """Summarise values: ``mean = sum(x) / n``, ``sd = sqrt(sum((x - mean)^2) / (n - 1))``.

    The mean is ``None`` for no values, the sd for fewer than two.
    """
    x = np.asarray(values, dtype=np.float64)
    n = int(x.size)
    mean = finite_or_none(x.mean()) if n else None
    sd = finite_or_none(x.std(ddof=1)) if n > 1 else None
    return Summary(n, mean, sd)
