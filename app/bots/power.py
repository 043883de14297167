"""Sample size of a two-group study from an effect size (e.g. a pilot's Cohen's d).

The study compares the groups with a two-tailed Student t-test (SPEC section 5). For groups
of n1 and n2 participants and a true standardised difference d, the t statistic follows a
noncentral t distribution with df = n1 + n2 - 2 and noncentrality
delta = d sqrt(n1 n2 / (n1 + n2)), so the power at level alpha is

    power = P(T > t_crit) + P(T < -t_crit),  T ~ nct(df, delta),  t_crit = t_{1 - alpha/2, df}.

The sample size is the smallest n per group (n1 = n2 = n) whose power reaches the goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from scipy import stats

_N_MAX = 10**7
"""No study plans more participants per group; beyond this the effect is treated as nil."""


@dataclass(frozen=True)
class SampleSize:
    """Participants per group for a two-tailed two-sample t-test.

    Attributes
    ----------
    effect : float
        The standardised difference d (its sign does not matter).
    alpha : float
        The significance level.
    goal : float
        The power asked for.
    n_per_group : int
        The smallest group size with power >= goal.
    achieved_power : float
        The power at ``n_per_group``.
    """

    effect: float
    alpha: float
    goal: float
    n_per_group: int
    achieved_power: float

    @property
    def n_total(self) -> int:
        return 2 * self.n_per_group


def _check_level(name: str, value: float) -> None:
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise ValueError(f"{name} must lie strictly between 0 and 1, got {value}")


def t_test_power(effect: float, n1: int, n2: int, alpha: float = 0.05) -> float:
    """Power of the two-tailed Student t-test for groups of ``n1`` and ``n2`` (module doc).

    Raises
    ------
    ValueError
        When a group has fewer than 2 participants, ``alpha`` is not in (0, 1) or ``effect``
        is not finite.
    """
    _check_level("alpha", alpha)
    if n1 < 2 or n2 < 2:
        raise ValueError(f"each group needs at least 2 participants, got {n1} and {n2}")
    if not math.isfinite(effect):
        raise ValueError(f"the effect size must be a finite number, got {effect}")
    df = n1 + n2 - 2
    delta = abs(effect) * math.sqrt(n1 * n2 / (n1 + n2))
    t_crit = stats.t.ppf(1.0 - alpha / 2.0, df)
    power = float(stats.nct.sf(t_crit, df, delta) + stats.nct.cdf(-t_crit, df, delta))
    if not math.isfinite(power):
        # scipy's noncentral t gives NaN for some large noncentralities (d = 50 with two
        # per group, say: a pilot group whose values hardly differ); the power is 1 there
        # to double precision, as the normal approximation, exact in that limit, says.
        power = float(stats.norm.sf(t_crit - delta) + stats.norm.cdf(-t_crit - delta))
    return min(power, 1.0)


def sample_size(effect: float, alpha: float = 0.05, power: float = 0.8) -> SampleSize:
    """The smallest equal group size whose t-test power reaches ``power``.

    Power grows with n, so the answer is bracketed by doubling and then found by bisection.

    Raises
    ------
    ValueError
        When ``alpha`` or ``power`` is not in (0, 1), when ``power`` <= ``alpha`` (even a nil
        effect is "detected" at the rate alpha), or when the effect is 0 or so small that
        more than ten million per group would be needed.
    """
    _check_level("alpha", alpha)
    _check_level("power", power)
    if power <= alpha:
        raise ValueError(f"power ({power}) must be larger than alpha ({alpha})")
    if not math.isfinite(effect) or effect == 0.0:
        raise ValueError(f"the effect size must be a finite number other than 0, got {effect}")

    def enough(n: int) -> bool:
        return t_test_power(effect, n, n, alpha) >= power

    low, high = 1, 2  # invariant once bracketed: not enough(low) or low == 1, enough(high)
    while not enough(high):
        low, high = high, 2 * high
        if high > _N_MAX:
            raise ValueError(
                f"an effect of d = {effect:g} needs more than {_N_MAX:,} participants per group"
            )
    while high - low > 1:
        middle = (low + high) // 2
        if enough(middle):
            high = middle
        else:
            low = middle
    return SampleSize(
        effect=abs(effect),
        alpha=alpha,
        goal=power,
        n_per_group=high,
        achieved_power=t_test_power(effect, high, high, alpha),
    )


@dataclass(frozen=True)
class ContrastPower:
    """What a pilot's contrast says about the sample size of the real study.

    Attributes
    ----------
    label : str
        The contrast, e.g. ``"guidance: P1 -> P3 (S1)"``.
    measure : str
        The measure compared, e.g. ``"abs_det_phibar"``.
    n_per_group : tuple of int
        The pilot's group sizes after the outlier rule.
    effect : float or None
        The pilot's Cohen's d, None when no test was possible.
    pilot_power : float or None
        The power the pilot's own group sizes had against that effect.
    needed : SampleSize or None
        The participants per group to detect it at the planned alpha and power; None when
        the effect is missing, zero or too small to plan for.
    """

    label: str
    measure: str
    n_per_group: tuple[int, ...]
    effect: float | None
    pilot_power: float | None
    needed: SampleSize | None


def contrast_powers(
    analysis: dict[str, Any], alpha: float = 0.05, power: float = 0.8
) -> list[ContrastPower]:
    """The sample size each comparison of an analysis calls for.

    ``analysis`` is the JSON form of an analysis (``analysis.json`` of a report, from
    ``app.analysis.report.analysis_json``), so a report written on another machine can be
    planned from.

    Raises
    ------
    ValueError
        When ``analysis`` is not such a document, or ``alpha``/``power`` are invalid.
    """
    _check_level("alpha", alpha)
    _check_level("power", power)
    if power <= alpha:
        raise ValueError(f"power ({power}) must be larger than alpha ({alpha})")
    try:
        comparisons = analysis["comparisons"]
        rows = []
        for contrast in comparisons:
            sizes = tuple(int(sample["summary"]["n"]) for sample in contrast["samples"])
            test = contrast["test"]
            effect = None if test is None else test["cohens_d"]
            rows.append((contrast["label"], contrast["measure"], sizes, effect))
    except (KeyError, TypeError) as exc:
        raise ValueError(f"not an analysis document: missing or malformed {exc}") from None
    out = []
    for label, measure, sizes, effect in rows:
        pilot_power = None
        needed = None
        if effect is not None and len(sizes) == 2 and min(sizes) >= 2:
            pilot_power = t_test_power(effect, sizes[0], sizes[1], alpha)
        if effect:
            try:
                needed = sample_size(effect, alpha, power)
            except ValueError:
                needed = None  # an effect too small to plan any study for
        out.append(ContrastPower(label, measure, sizes, effect, pilot_power, needed))
    return out


def power_table_markdown(rows: list[ContrastPower], alpha: float, power: float) -> str:
    """The sample-size plan as a Markdown table."""
    lines = [
        f"## Sample size for the study (two-tailed t-test, alpha {alpha:g}, power {power:g})",
        "",
        "Cohen's d of each comparison in this data, the power these group sizes had against "
        "it, and the participants per group a study needs to detect it.",
        "",
        "| comparison | measure | n per group | Cohen's d | power here | needed per group "
        "| achieved power |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        sizes = " + ".join(str(n) for n in row.n_per_group)
        effect = "–" if row.effect is None else f"{row.effect:.3f}"
        here = "–" if row.pilot_power is None else f"{row.pilot_power:.3f}"
        if row.effect is None:
            needed, achieved = "no test in this data", "–"
        elif row.needed is None:
            needed, achieved = "effect too small to plan for", "–"
        else:
            needed, achieved = str(row.needed.n_per_group), f"{row.needed.achieved_power:.3f}"
        lines.append(
            f"| {row.label} | {row.measure} | {sizes} | {effect} | {here} | {needed} | {achieved} |"
        )
    return "\n".join(lines)
