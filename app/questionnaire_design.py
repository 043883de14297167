"""Questionnaires in the study file: where each appears and its items, validated at load.

A ``[[questionnaires]]`` table has a ``name``, a ``title``, its place (``at = "start"``
before the first phase, ``after_phase = N`` between phases, or ``at = "end"`` after the
last) and ``[[questionnaires.items]]``, each of one kind:

- ``single_choice``: ``options``; the answer is one of them (a string).
- ``multiple_choice``: ``options``; the answer is a list of distinct options.
- ``likert``: ``points`` evenly spaced integers from ``min`` (default 1) to ``max``
  (default min + points - 1), with ``low_label`` and ``high_label`` at the ends; the answer
  is one of those integers (NASA-TLX: 21 points from 0 to 100).
- ``number``: ``min``, ``max``, optional ``unit`` and ``integer``; the answer is a number
  in [min, max].
- ``text``: ``max_length`` characters at most; the answer is a string.

Every item is ``required`` (the default) or optional (its answer may be missing or null).
A questionnaire with ``enabled = false`` is checked like any other and then left out of
the study, so an example block kept in a study file cannot rot while it is off.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    computed_field,
    field_validator,
    model_validator,
)

Identifier = Annotated[str, Field(min_length=1, max_length=48, pattern=r"^[a-z][a-z0-9_]*$")]
Label = Annotated[str, Field(min_length=1, max_length=500)]
OptionText = Annotated[str, Field(min_length=1, max_length=200)]
FiniteNumber = Annotated[float, Field(allow_inf_nan=False)]

ITEM_KINDS = ("single_choice", "multiple_choice", "likert", "number", "text")
#: The most characters a text item may allow (and what a draft may hold per value).
MAX_TEXT_LENGTH = 2000
MAX_LIKERT_POINTS = 101
MAX_OPTIONS = 50


class _Item(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Identifier
    text: Label
    required: bool = True


def _distinct(options: tuple[str, ...]) -> tuple[str, ...]:
    repeated = sorted({option for option in options if options.count(option) > 1})
    if repeated:
        raise ValueError(f"options must be distinct; repeated: {repeated}")
    return options


class SingleChoiceItem(_Item):
    kind: Literal["single_choice"]
    options: tuple[OptionText, ...] = Field(min_length=2, max_length=MAX_OPTIONS)

    _distinct_options = field_validator("options")(_distinct)


class MultipleChoiceItem(_Item):
    kind: Literal["multiple_choice"]
    options: tuple[OptionText, ...] = Field(min_length=1, max_length=MAX_OPTIONS)

    _distinct_options = field_validator("options")(_distinct)


class LikertItem(_Item):
    kind: Literal["likert"]
    points: int = Field(ge=2, le=MAX_LIKERT_POINTS)
    low_label: Label
    high_label: Label
    min: int = 1
    max: int | None = None

    @model_validator(mode="after")
    def _evenly_spaced(self) -> LikertItem:
        top = self.max if self.max is not None else self.min + self.points - 1
        span = top - self.min
        if span <= 0 or span % (self.points - 1):
            raise ValueError(
                f"max - min ({span}) must be a positive multiple of points - 1 "
                f"({self.points - 1}), so that the {self.points} points are whole numbers"
            )
        return self

    @computed_field  # type: ignore[prop-decorator]
    @property
    def values(self) -> tuple[int, ...]:
        """The answers the scale allows, from the low end to the high end."""
        top = self.max if self.max is not None else self.min + self.points - 1
        step = (top - self.min) // (self.points - 1)
        return tuple(range(self.min, top + 1, step))


class NumberItem(_Item):
    kind: Literal["number"]
    min: FiniteNumber
    max: FiniteNumber
    unit: Annotated[str, Field(min_length=1, max_length=32)] | None = None
    integer: bool = False

    @model_validator(mode="after")
    def _bounds_in_order(self) -> NumberItem:
        if self.min >= self.max:
            raise ValueError(f"min ({self.min:g}) must be less than max ({self.max:g})")
        return self


class TextItem(_Item):
    kind: Literal["text"]
    max_length: int = Field(default=200, ge=1, le=MAX_TEXT_LENGTH)


QuestionnaireItem = Annotated[
    SingleChoiceItem | MultipleChoiceItem | LikertItem | NumberItem | TextItem,
    Field(discriminator="kind"),
]


class QuestionnaireDesign(BaseModel):
    """One questionnaire: its name (its key in the API and the export), place and items."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Identifier
    title: Label
    intro: Label | None = None
    at: Literal["start", "end"] | None = None
    after_phase: int | None = Field(default=None, ge=1)
    enabled: bool = True
    items: tuple[QuestionnaireItem, ...] = Field(min_length=1, max_length=100)

    @model_validator(mode="after")
    def _one_place_and_distinct_items(self) -> QuestionnaireDesign:
        if (self.at is None) == (self.after_phase is None):
            raise ValueError(
                'give exactly one of at = "start", at = "end" or after_phase = N '
                "(where the questionnaire appears)"
            )
        names = [item.name for item in self.items]
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise ValueError(f"item names must be distinct within a questionnaire: {repeated}")
        return self

    def item(self, name: str) -> QuestionnaireItem | None:
        return next((item for item in self.items if item.name == name), None)

    def place(self, phases_total: int) -> int:
        """How many phases come before it: 0 at the start, phases_total at the end."""
        if self.at == "start":
            return 0
        if self.at == "end":
            return phases_total
        assert self.after_phase is not None  # one of the three, by the validator
        return self.after_phase
