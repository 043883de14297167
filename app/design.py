"""The study design: which skills, which phases, who is guided, the noise and the box.

A lab runs a variant of the paper's study by writing a TOML file (``TEACHLAB_STUDY_FILE``)
instead of changing code. The file is validated when the app starts; an error names the
bad key and the line it is on, so a typo is found without reading a traceback. The
built-in default is exactly the paper's study (SPEC section 4); ``studies/paper.toml``
spells it out as a starting point.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Annotated

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from app.i18n import SOURCE_LANGUAGE, available_languages, locale_of, translations

GroupName = Annotated[str, Field(min_length=1, max_length=32, pattern=r"^[a-z][a-z0-9_]*$")]


class DesignError(ValueError):
    """A study file that cannot be read or does not describe a valid study."""


class _InvalidAt(ValueError):
    """A whole-design check that failed at the key ``loc`` (pydantic would report no key)."""

    def __init__(self, loc: tuple[int | str, ...], message: str) -> None:
        super().__init__(message)
        self.loc = loc


class PhaseDesign(BaseModel):
    """One phase = one trial: the skill shown and the groups that may ask for the score."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    skill: str = Field(min_length=1)
    guided_groups: tuple[GroupName, ...] = ()


def _paper_phases() -> tuple[PhaseDesign, ...]:
    # SPEC section 4: S1, S2 alternate; only the target group is guided, in P3.
    skills = ("S1", "S2", "S1", "S2", "S1", "S2")
    return tuple(
        PhaseDesign(skill=skill, guided_groups=("target",) if number == 3 else ())
        for number, skill in enumerate(skills, start=1)
    )


class StudyDesign(BaseModel):
    """The protocol of a human-teacher study, validated as a whole."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    skills: tuple[str, ...] = Field(default=("S1", "S2"), min_length=1)
    phases: tuple[PhaseDesign, ...] = Field(default_factory=_paper_phases, min_length=1)
    groups: tuple[GroupName, ...] = Field(default=("target", "control"), min_length=2)
    sigma: float = Field(default=0.1, ge=0.0, allow_inf_nan=False)
    points_per_trial: int = Field(default=2, ge=1, le=20)
    v_max: float = Field(default=5.0, gt=0.0, allow_inf_nan=False)
    block_size: int = Field(default=4, ge=2)
    inactivity_timeout_minutes: float = Field(default=60.0, gt=0.0, allow_inf_nan=False)
    completion_url: str | None = Field(
        default=None,
        pattern=r"^https?://",
        description="Where a finished participant is sent, e.g. Prolific's completion link; "
        "'{completion_code}' in it is replaced by the participant's code.",
    )
    require_external_id: bool = Field(
        default=False,
        description="Whether a participant must come with the recruiter's id (the link's "
        "PROLIFIC_PID or participant parameter); without one, enrolment is refused.",
    )
    external_id_pattern: str | None = Field(
        default=None,
        min_length=1,
        description="A regular expression the whole recruiter id must match, e.g. "
        "'^[0-9a-f]{24}$' for Prolific's ids; another id is refused.",
    )

    @field_validator("external_id_pattern")
    @classmethod
    def _valid_regular_expression(cls, pattern: str | None) -> str | None:
        if pattern is not None:
            try:
                re.compile(pattern)
            except re.error as exc:
                raise ValueError(f"not a valid regular expression ({exc}): {pattern!r}") from None
        return pattern

    language: str = Field(
        default=SOURCE_LANGUAGE,
        description="The participant pages' language (a catalog in app/locale); with "
        "`languages`, the one for browsers that ask for none of them.",
    )
    languages: tuple[str, ...] = Field(
        default=(),
        description="Languages the participant's browser may choose among (its "
        "Accept-Language); empty: every participant sees `language`.",
    )

    @field_validator("language")
    @classmethod
    def _check_language(cls, language: str) -> str:
        _require_catalog(language)
        return language

    @field_validator("languages")
    @classmethod
    def _check_languages(cls, languages: tuple[str, ...]) -> tuple[str, ...]:
        for language in languages:
            _require_catalog(language)
        if len(set(languages)) != len(languages):
            raise ValueError(f"languages must be distinct, got {list(languages)}")
        return languages

    @model_validator(mode="after")
    def _check_consistency(self) -> StudyDesign:
        if self.languages and self.language not in self.languages:
            raise _InvalidAt(
                ("languages",),
                f"languages {list(self.languages)} must include language {self.language!r}, "
                "the language of a browser that asks for none of them",
            )
        if len(set(self.groups)) != len(self.groups):
            raise _InvalidAt(("groups",), f"groups must be distinct, got {list(self.groups)}")
        if self.block_size % len(self.groups):
            raise _InvalidAt(
                ("block_size",),
                f"block_size {self.block_size} must be a multiple of the number of groups "
                f"({len(self.groups)}) so that every block is balanced",
            )
        for number, phase in enumerate(self.phases, start=1):
            if phase.skill not in self.skills:
                raise _InvalidAt(
                    ("phases", number - 1, "skill"),
                    f"phase {number} uses skill {phase.skill!r}, which is not in skills "
                    f"{list(self.skills)}",
                )
            unknown = sorted(set(phase.guided_groups) - set(self.groups))
            if unknown:
                raise _InvalidAt(
                    ("phases", number - 1, "guided_groups"),
                    f"phase {number} guides unknown group(s) {unknown}; groups are "
                    f"{list(self.groups)}",
                )
        return self

    @property
    def phases_total(self) -> int:
        return len(self.phases)

    @property
    def q_range(self) -> tuple[float, float]:
        return (-math.pi, math.pi)

    @property
    def qd_range(self) -> tuple[float, float]:
        return (-self.v_max, self.v_max)

    def phase(self, number: int) -> PhaseDesign:
        """The phase with the 1-based ``number`` (IndexError outside 1..phases_total)."""
        if not 1 <= number <= self.phases_total:
            raise IndexError(f"phase {number} is not in 1..{self.phases_total}")
        return self.phases[number - 1]

    def is_guided(self, number: int, group: str) -> bool:
        return group in self.phase(number).guided_groups

    def external_id_problem(self, external_id: str | None) -> str | None:
        """Why this study refuses the recruiter id ``external_id``, or None if it takes it.

        The pattern must match the whole id (``re.fullmatch``: a trailing newline does not
        slip past a ``$``).
        """
        if external_id is None:
            if self.require_external_id:
                return (
                    "this study needs the recruiter's participant id; open the study from "
                    "the link your recruiter gave you"
                )
            return None
        if self.external_id_pattern is not None and not re.fullmatch(
            self.external_id_pattern, external_id
        ):
            return (
                f"{external_id!r} is not a participant id of this study's recruiter (it must "
                f"match {self.external_id_pattern}); open the study from the link your "
                "recruiter gave you"
            )
        return None

    def completion_link(self, completion_code: str) -> str | None:
        if self.completion_url is None:
            return None
        return self.completion_url.replace("{completion_code}", completion_code)


def _require_catalog(language: str) -> None:
    """A language the pages can be shown in: its catalog exists, reads, and Babel knows
    how the language writes numbers (checked at load, not at a participant's first page)."""
    if language not in available_languages():
        raise ValueError(
            f"no catalog for language {language!r}; available: {list(available_languages())} "
            "(the README says how to add one)"
        )
    locale_of(language)
    translations(language)


def default_design() -> StudyDesign:
    """The paper's study, SPEC section 4."""
    return StudyDesign()


def _check_known_skills(design: StudyDesign) -> None:
    # Imported here so that reading a design does not load numpy until a file is checked.
    from app.teaching import get_skill

    for name in design.skills:
        try:
            get_skill(name)
        except KeyError as exc:
            raise DesignError(f"skills: {exc.args[0]}") from None


_TABLE_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")
_KEY_LINE = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")


def _line_of(text: str, loc: tuple[int | str, ...]) -> int | None:
    """The 1-based line of the key at ``loc`` (a pydantic error location) in TOML ``text``.

    tomllib keeps no positions, so this follows the two shapes a study file uses: top-level
    ``key = value`` lines and ``[[phases]]`` tables; anything else falls back to the line
    of the enclosing top-level key.
    """
    if not loc:
        return None
    top = str(loc[0])
    tables: list[tuple[str, int]] = []  # (table name, line) in order of appearance
    current: str | None = None
    top_level_line: int | None = None
    key_lines: dict[tuple[str | None, int], dict[str, int]] = {}
    occurrence: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        header = _TABLE_HEADER.match(line)
        if header:
            current = header.group(2).strip()
            index = occurrence.get(current, -1) + 1
            occurrence[current] = index
            tables.append((current, number))
            key_lines[(current, index)] = {}
            continue
        key = _KEY_LINE.match(line)
        if not key:
            continue
        if current is None:
            if key.group(1) == top:
                top_level_line = number
        else:
            key_lines[(current, occurrence[current])].setdefault(key.group(1), number)
    if len(loc) >= 2 and isinstance(loc[1], int) and (top, loc[1]) in key_lines:
        in_table = key_lines[(top, loc[1])]
        if len(loc) >= 3 and str(loc[2]) in in_table:
            return in_table[str(loc[2])]
        headers = [line for name, line in tables if name == top]
        return headers[loc[1]]
    if top_level_line is not None:
        return top_level_line
    return next((line for name, line in tables if name == top), None)


def _describe(loc: tuple[int | str, ...]) -> str:
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def parse_design(text: str, source: str = "<study file>") -> StudyDesign:
    """Validate the TOML ``text`` of a study file; DesignError names the key and line."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"{source}: not valid TOML: {exc}") from None
    try:
        design = StudyDesign.model_validate(data)
    except ValidationError as exc:
        error = exc.errors()[0]
        cause = error.get("ctx", {}).get("error")
        loc = cause.loc if isinstance(cause, _InvalidAt) else tuple(error["loc"])
        message = error["msg"].removeprefix("Value error, ")
        line = _line_of(text, loc)
        where = f"{source}, line {line}" if line else source
        raise DesignError(f"{where}: {_describe(loc)}: {message}") from None
    _check_known_skills(design)
    return design


def load_design(path: Path | str) -> StudyDesign:
    """Read and validate a study file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DesignError(f"cannot read study file {path}: {exc.strerror}") from None
    return parse_design(text, source=str(path))


def design_from_settings(study_file: Path | None) -> StudyDesign:
    """The study named by ``TEACHLAB_STUDY_FILE``, or the paper's when it is unset."""
    return default_design() if study_file is None else load_design(study_file)
