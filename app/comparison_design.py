"""Comparisons in the study file: which changes the analysis tests, validated at load.

A ``[[comparisons]]`` table has a ``name``, a ``measure`` (one of :data:`MEASURE_NAMES`, or a
list of them: the comparison is then tested once per measure) and the ``earlier`` and the
``later`` trial, each ``{phase = N, trial = M}`` with ``trial`` defaulting to 1::

    [[comparisons]]
    name = "guidance"
    measure = ["abs_det_phibar", "e_rmse"]
    earlier = {phase = 1}
    later = {phase = 3}

Without any, the analysis derives the paper's four from the phase table
(:func:`app.analysis.plan.plan_from_phases`). What a measure needs of a trial is in
:data:`MEASURE_DEMONSTRATIONS` (SPEC section 7): ``|det Phibar|`` scores the states a
participant chose, so a trial whose states the study gives has none worth comparing; the
action error compares the actions a participant set, which only an actions trial has.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal, get_args

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator

Measure = Literal["abs_det_phibar", "e_rmse", "e_l2", "action_error"]
#: Every measure a comparison may name, in the order the report and the figure show them.
MEASURE_NAMES: tuple[Measure, ...] = get_args(Measure)
Demonstration = Literal["states", "actions"]
#: The kinds of demonstration (SPEC section 7) a trial must have for the measure to apply.
MEASURE_DEMONSTRATIONS: dict[Measure, frozenset[Demonstration]] = {
    "abs_det_phibar": frozenset({"states"}),
    "e_rmse": frozenset({"states", "actions"}),
    "e_l2": frozenset({"states", "actions"}),
    "action_error": frozenset({"actions"}),
}

Identifier = Annotated[str, Field(min_length=1, max_length=48, pattern=r"^[a-z][a-z0-9_]*$")]


class TrialReference(BaseModel):
    """A trial of the study: its phase and its number within the phase, both 1-based."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    phase: int = Field(ge=1)
    trial: int = Field(default=1, ge=1)

    def __str__(self) -> str:
        return f"phase {self.phase} trial {self.trial}"


def _one_or_more(value: Any) -> Any:
    """``measure = "e_rmse"`` is a list of one."""
    return (value,) if isinstance(value, str) else value


def _distinct(measures: tuple[Measure, ...]) -> tuple[Measure, ...]:
    if len(set(measures)) != len(measures):
        raise ValueError(f"measures must be distinct, got {list(measures)}")
    return measures


class ComparisonDesign(BaseModel):
    """One ``[[comparisons]]`` table: the change ``later - earlier`` of each of its measures."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Identifier
    measures: Annotated[
        tuple[Measure, ...], BeforeValidator(_one_or_more), Field(alias="measure", min_length=1)
    ]
    earlier: TrialReference
    later: TrialReference

    _check_distinct = field_validator("measures")(_distinct)


@dataclass(frozen=True)
class PhaseShape:
    """What a comparison needs to know of a phase: its trials and how it is demonstrated."""

    trials: int = 1
    demonstration: Demonstration = "states"


class ComparisonProblem(ValueError):
    """A comparison that does not fit the study, at ``[[comparisons]]`` ``index`` and ``key``."""

    def __init__(self, index: int, key: tuple[str, ...], message: str) -> None:
        super().__init__(message)
        self.index = index
        self.key = key


def check_comparisons(
    comparisons: Sequence[ComparisonDesign], phases: Sequence[PhaseShape]
) -> None:
    """Refuse a comparison that names no trial of ``phases`` or a measure that does not apply.

    Raises
    ------
    ComparisonProblem
        At the first fault: a repeated name, a phase or trial outside the study, an earlier
        trial that is not before the later one, or a measure that the demonstration of one
        of the two trials does not have.
    """
    seen: set[str] = set()
    for index, comparison in enumerate(comparisons):
        if comparison.name in seen:
            raise ComparisonProblem(
                index, ("name",), f"comparison name {comparison.name!r} is used twice"
            )
        seen.add(comparison.name)
        for side in ("earlier", "later"):
            _check_trial(index, side, getattr(comparison, side), phases)
        earlier, later = comparison.earlier, comparison.later
        if (earlier.phase, earlier.trial) >= (later.phase, later.trial):
            raise ComparisonProblem(
                index,
                ("later",),
                f"the later trial ({later}) must come after the earlier one ({earlier})",
            )
        for side in ("earlier", "later"):
            reference: TrialReference = getattr(comparison, side)
            demonstration = phases[reference.phase - 1].demonstration
            for measure in comparison.measures:
                if demonstration not in MEASURE_DEMONSTRATIONS[measure]:
                    raise ComparisonProblem(
                        index,
                        ("measure",),
                        f"{measure} does not apply to phase {reference.phase}, whose "
                        f"demonstration is {demonstration!r}; it needs "
                        f"{' or '.join(sorted(MEASURE_DEMONSTRATIONS[measure]))}",
                    )


def _check_trial(
    index: int, side: str, reference: TrialReference, phases: Sequence[PhaseShape]
) -> None:
    if reference.phase > len(phases):
        raise ComparisonProblem(
            index,
            (side, "phase"),
            f"phase {reference.phase} is not a phase of the study (1..{len(phases)})",
        )
    trials = phases[reference.phase - 1].trials
    if reference.trial > trials:
        raise ComparisonProblem(
            index,
            (side, "trial"),
            f"phase {reference.phase} has {trials} trial{'s' if trials != 1 else ''}, "
            f"so trial {reference.trial} does not exist",
        )
