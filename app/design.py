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
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from app.comparison_design import ComparisonDesign, ComparisonProblem, PhaseShape, check_comparisons
from app.consent_design import ConsentDesign, consent_problem
from app.i18n import SOURCE_LANGUAGE, available_languages, locale_of, translations
from app.phase_design import (
    FeedbackKind,
    GroupName,
    PhaseDesign,
    PhaseInvalid,
    robot_phase_problems,
)
from app.questionnaire_design import ITEM_KINDS, QuestionnaireDesign
from app.session_design import SessionDesign, session_problem
from app.skill_design import (
    DEFAULT_ROBOT,
    FiniteNumber,
    LocatedError,
    Problem,
    SkillTable,
    build_skill,
    default_velocity_bound,
    domain_of,
    domain_problems,
)

if TYPE_CHECKING:
    from app.teaching import Domain, Robot, Skill


class DesignError(ValueError):
    """A study file that cannot be read or does not describe a valid study."""


class _InvalidAt(ValueError):
    """A whole-design check that failed at the key ``loc`` (pydantic would report no key)."""

    def __init__(self, loc: tuple[int | str, ...], message: str) -> None:
        super().__init__(message)
        self.loc = loc


# Where a participant's visit ends: the study done, consent declined, or a return visit too late
# (closed). Each may send the participant back to the recruiter with that outcome's code.
Outcome = Literal["completed", "declined", "closed"]
# Prolific's completion link; its completion codes belong to the study, one per outcome.
PROLIFIC_COMPLETION_URL = "https://app.prolific.com/submissions/complete?cc={code}"
# A recruiter's completion code goes into a URL as it is: letters, digits, '-' and '_' only.
RECRUITER_CODE = re.compile(r"^[A-Za-z0-9_-]{4,64}$")
HTTP_URL = re.compile(r"^https?://[^\s/?#]+\S*$")
PARTICIPANT_CODE_FIELD = "{completion_code}"


class RecruiterCode(BaseModel):
    """A completion code of the recruiter's, put into ``[completion] url`` at ``{code}``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    code: str


def _outcome_link(value: Any) -> Any:
    """An outcome's link as written: a URL, or ``{code = "..."}``; refused with a reason."""
    if isinstance(value, str):
        if not HTTP_URL.match(value):
            raise ValueError(f"must be an http:// or https:// URL, got {value!r}")
        return value
    if isinstance(value, dict):
        if set(value) != {"code"}:
            raise ValueError(f'a code is written {{code = "..."}}, got keys {sorted(value)}')
        code = value["code"]
        if not isinstance(code, str) or not RECRUITER_CODE.match(code):
            raise ValueError(
                "code must be the recruiter's completion code: 4 to 64 letters, digits, "
                f"'-' or '_' (e.g. I2PWSFRG), got {code!r}"
            )
        return RecruiterCode(code=code)
    raise ValueError(f'must be a URL or {{code = "..."}}, got {value!r}')


OutcomeLink = Annotated[str | RecruiterCode, BeforeValidator(_outcome_link)]


@dataclass(frozen=True)
class SessionEnd:
    """The recruiter's outcome of a session that another follows: its code, when it is
    one (the participant enters it), and the link that confirms it."""

    code: str | None
    link: str


class CompletionLinks(BaseModel):
    """The ``[completion]`` table: where the participant goes at each outcome.

    An outcome is a whole URL or a code; a code is put into ``url`` (Prolific's link by
    default). ``{completion_code}`` in a link is replaced by the participant's own code
    (for recruiters that verify codes themselves); a participant who declines consent has
    none, so the declined link cannot ask for it.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    url: str = PROLIFIC_COMPLETION_URL
    completed: OutcomeLink | None = None
    declined: OutcomeLink | None = None
    closed: OutcomeLink | None = None
    # The end of session 1, 2, ... before the last (whose end is ``completed``): a
    # recruiter that runs each visit as a study of its own needs a code for each.
    sessions: dict[int, OutcomeLink] = Field(default_factory=dict)

    @field_validator("url")
    @classmethod
    def _code_url(cls, value: str) -> str:
        if not HTTP_URL.match(value) or "{code}" not in value:
            raise ValueError(
                f"must be an http:// or https:// URL with {{code}} where a code goes, got {value!r}"
            )
        return value

    @model_validator(mode="after")
    def _declined_has_no_participant_code(self) -> CompletionLinks:
        if isinstance(self.declined, str) and PARTICIPANT_CODE_FIELD in self.declined:
            raise _InvalidAt(
                ("completion", "declined"),
                f"a participant who declines consent has no {PARTICIPANT_CODE_FIELD}: "
                "use the recruiter's code for that outcome",
            )
        for number, link in self.sessions.items():
            if isinstance(link, str) and PARTICIPANT_CODE_FIELD in link:
                raise _InvalidAt(
                    ("completion", "sessions", str(number)),
                    f"the end of a session gives no {PARTICIPANT_CODE_FIELD} (the participant's "
                    "own code comes at the end of the study): use the recruiter's code",
                )
        return self

    def session_end(self, session: int) -> SessionEnd | None:
        """What ends ``session`` (not the last) at the recruiter's, if the study says."""
        link = self.sessions.get(session)
        if isinstance(link, RecruiterCode):
            return SessionEnd(code=link.code, link=self.url.replace("{code}", link.code))
        return None if link is None else SessionEnd(code=None, link=link)

    def template(self, outcome: Outcome) -> str | None:
        """The outcome's link, ``{completion_code}`` still in it; None when it has none."""
        link: str | RecruiterCode | None = getattr(self, outcome)
        if isinstance(link, RecruiterCode):
            return self.url.replace("{code}", link.code)
        return link


VIDEO_TYPES = {".mp4": "video/mp4", ".webm": "video/webm"}
LANGUAGE_TAG = r"^[a-z]{2,3}(-[A-Za-z0-9]{2,8})*$"


def _file_beside_study(value: Any, info: ValidationInfo) -> Any:
    """A path relative to the study file's folder (the context's ``base_dir``), resolved."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"must be a file name (a string), got {value!r}")
    base_dir = (info.context or {}).get("base_dir") or Path.cwd()
    path = (Path(base_dir) / value).resolve()
    if not path.is_file():
        raise ValueError(f"{value!r} is not a file (looked for {path})")
    return path


class InstructionVideo(BaseModel):
    """The ``[instruction_video]`` table: a video shown before the walk-through.

    Captions are required: WCAG 2.2 success criterion 1.2.2 (level A) asks for them on every
    prerecorded video with sound, and teachlab cannot tell whether a file has sound; a
    silent video ships a caption file that says so.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    file: Annotated[Path, BeforeValidator(_file_beside_study)]
    captions: Annotated[Path, BeforeValidator(_file_beside_study)]
    captions_language: str = Field(default="en", pattern=LANGUAGE_TAG)
    captions_label: str = Field(default="English", min_length=1, max_length=64)

    @field_validator("file")
    @classmethod
    def _playable(cls, path: Path) -> Path:
        if path.suffix.lower() not in VIDEO_TYPES:
            raise ValueError(f"must be an MP4 or WebM file (.mp4, .webm), got {path.name!r}")
        return path

    @field_validator("captions")
    @classmethod
    def _webvtt(cls, path: Path) -> Path:
        with path.open("rb") as captions:
            start = captions.read(9).removeprefix(b"\xef\xbb\xbf")
        if path.suffix.lower() != ".vtt" or not start.startswith(b"WEBVTT"):
            raise ValueError(
                f"must be a WebVTT file (.vtt, starting with WEBVTT), got {path.name!r}"
            )
        return path

    @property
    def media_type(self) -> str:
        return VIDEO_TYPES[self.file.suffix.lower()]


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

    robot: str = Field(
        default=DEFAULT_ROBOT,
        description="The learner robot the participants teach (app.teaching.robots).",
    )
    skills: tuple[str, ...] = Field(default=("S1", "S2"), min_length=1)
    skill_tables: tuple[SkillTable, ...] = Field(
        default=(),
        description="The [[skills]] tables that define skills of the study's own (read from "
        "the file's skills; not a key of the file).",
    )
    domain: dict[str, tuple[FiniteNumber, FiniteNumber]] = Field(
        default_factory=dict,
        description="[min, max] of via-point coordinates, replacing the robot's default "
        "interval (velocities: [-v_max, v_max]).",
    )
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
        description="Where a finished participant is sent (the older, single-outcome form of "
        "[completion] completed); '{completion_code}' in it is replaced by the participant's "
        "code.",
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
    completion: CompletionLinks = Field(default_factory=CompletionLinks)
    consent: ConsentDesign = Field(
        default_factory=ConsentDesign,
        description="The consent page and who to contact: the lab's own text, or the "
        "default's contact, duration, ethics reference and data-handling lines "
        "(app.consent_design).",
    )
    instruction_video: InstructionVideo | None = None
    questionnaires: tuple[QuestionnaireDesign, ...] = Field(
        default=(),
        description="Questionnaires between the phases, in the order they are asked; "
        "those with enabled = false are checked, then left out.",
    )
    comparisons: tuple[ComparisonDesign, ...] = Field(
        default=(),
        description="The changes the analysis tests (app/comparison_design.py); none: the "
        "paper's four, derived from the phases.",
    )
    sessions: tuple[SessionDesign, ...] = Field(
        default=(),
        description="Return visits after the first session, in order (app.session_design); "
        "none: the study runs in one sitting.",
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

    @model_validator(mode="before")
    @classmethod
    def _read_skill_tables(cls, data: Any) -> Any:
        """``skills`` as names, from a list of names and ``[[skills]]`` tables; the tables that
        define a skill are kept in ``skill_tables``. A robot other than the pendulum takes
        its own velocity bound when the file gives no ``v_max``."""
        if not isinstance(data, dict):
            return data
        if "skill_tables" in data:
            raise _InvalidAt(("skill_tables",), "define skills as [[skills]] tables")
        data = dict(data)
        robot = data.get("robot", DEFAULT_ROBOT)
        if "v_max" not in data and isinstance(robot, str) and robot != DEFAULT_ROBOT:
            try:
                data["v_max"] = default_velocity_bound(robot)
            except KeyError as exc:
                raise _InvalidAt(("robot",), exc.args[0]) from None
        entries = data.get("skills")
        if not isinstance(entries, list) or not any(isinstance(e, dict) for e in entries):
            return data
        names: list[Any] = []
        tables: list[SkillTable] = []
        for index, entry in enumerate(entries):
            if not isinstance(entry, dict):
                names.append(entry)
                continue
            try:
                table = SkillTable.model_validate(entry)
            except ValidationError as exc:
                error = exc.errors()[0]
                raise _InvalidAt(
                    ("skills", index, *error["loc"]), error["msg"].removeprefix("Value error, ")
                ) from None
            if table.name in names:
                raise _InvalidAt(("skills", index, "name"), f"skill {table.name!r} is listed twice")
            names.append(table.name)
            if table.defines:
                tables.append(table)
        return {**data, "skills": names, "skill_tables": tables}

    @model_validator(mode="after")
    def _check_consistency(self) -> StudyDesign:
        if self.completion_url is not None and self.completion.completed is not None:
            raise _InvalidAt(
                ("completion", "completed"),
                "set either completion_url or [completion] completed, not both",
            )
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
            for group in phase.feedback:
                if group not in self.groups and group not in phase.guided_groups:
                    raise _InvalidAt(
                        ("phases", number - 1, "feedback", group),
                        f"phase {number} gives feedback to unknown group {group!r}; groups are "
                        f"{list(self.groups)}",
                    )
            unknown = sorted(set(phase.guided_groups) - set(self.groups))
            if unknown:
                raise _InvalidAt(
                    ("phases", number - 1, "guided_groups"),
                    f"phase {number} guides unknown group(s) {unknown}; groups are "
                    f"{list(self.groups)}",
                )
        try:
            check_comparisons(self.comparisons, self.phase_shapes)
        except ComparisonProblem as exc:
            raise _InvalidAt(("comparisons", exc.index, *exc.key), str(exc)) from None
        if problem := session_problem(self.sessions, self.phases_total):
            raise _InvalidAt(*problem)
        for number in self.completion.sessions:
            if not 1 <= number <= len(self.sessions):
                raise _InvalidAt(
                    ("completion", "sessions", str(number)),
                    _session_end_problem(number, len(self.sessions) + 1),
                )
        sessions_total = 1 + len(self.sessions)
        if problem := consent_problem(self.consent, self.language, self.languages, sessions_total):
            raise _InvalidAt(*problem)
        return self._check_questionnaires()

    def _check_questionnaires(self) -> StudyDesign:
        """Distinct names, places inside the study; then only the enabled ones are kept."""
        seen: set[str] = set()
        for index, questionnaire in enumerate(self.questionnaires):
            if questionnaire.name in seen:
                raise _InvalidAt(
                    ("questionnaires", index, "name"),
                    f"questionnaire name {questionnaire.name!r} is used twice",
                )
            seen.add(questionnaire.name)
            after = questionnaire.after_phase
            if after is not None and after >= self.phases_total:
                raise _InvalidAt(
                    ("questionnaires", index, "after_phase"),
                    f"after_phase must be in 1..{self.phases_total - 1} (between two of the "
                    f'{self.phases_total} phases); after the last phase, write at = "end"',
                )
        enabled = tuple(q for q in self.questionnaires if q.enabled)
        if len(enabled) == len(self.questionnaires):
            return self
        return self.model_copy(update={"questionnaires": enabled})

    @property
    def phases_total(self) -> int:
        return len(self.phases)

    @property
    def phase_shapes(self) -> tuple[PhaseShape, ...]:
        """Each phase's trials and demonstration, as the comparisons are checked against."""
        return tuple(PhaseShape(phase.trials, phase.demonstration) for phase in self.phases)

    @property
    def q_range(self) -> tuple[float, float]:
        """The pendulum's angle interval."""
        return self.domain.get("q", (-math.pi, math.pi))

    @property
    def qd_range(self) -> tuple[float, float]:
        """The pendulum's velocity interval."""
        return self.domain.get("qd", (-self.v_max, self.v_max))

    @property
    def robot_model(self) -> Robot:
        """The :class:`~app.teaching.Robot` the study teaches."""
        from app.teaching import get_robot

        return get_robot(self.robot)

    @property
    def via_domain(self) -> Domain:
        """Where the via points lie: the robot's domain with ``v_max`` and ``domain``."""
        return domain_of(self.robot_model, self.v_max, self.domain)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """The named coordinates of a via point, in the robot's order."""
        return self.robot_model.coordinate_names

    def skill(self, name: str) -> Skill:
        """The study's skill ``name``: a ``[[skills]]`` table's, else the built-in one.

        Raises
        ------
        KeyError
            For a name that is not a skill of the study.
        """
        from app.teaching import get_skill

        if name not in self.skills:
            raise KeyError(f"unknown skill {name!r}; the study's skills: {', '.join(self.skills)}")
        table = next((t for t in self.skill_tables if t.name == name), None)
        return get_skill(name) if table is None else build_skill(table, self.robot)

    def phase(self, number: int) -> PhaseDesign:
        """The phase with the 1-based ``number`` (IndexError outside 1..phases_total)."""
        if not 1 <= number <= self.phases_total:
            raise IndexError(f"phase {number} is not in 1..{self.phases_total}")
        return self.phases[number - 1]

    def is_guided(self, number: int, group: str) -> bool:
        """Whether ``group`` may ask for the score in phase ``number``."""
        return "score" in self.feedback(number, group)

    def feedback(self, number: int, group: str) -> tuple[FeedbackKind, ...]:
        """The feedback ``group`` gets in every trial of phase ``number`` ([] for none)."""
        return self.phase(number).feedback_of(group)

    def trials_of(self, number: int) -> int:
        """How many trials phase ``number`` has."""
        return self.phase(number).trials

    @property
    def has_multi_trial_phase(self) -> bool:
        """Whether some phase has more than one trial (the paper's have one each)."""
        return any(phase.trials > 1 for phase in self.phases)

    @property
    def has_actions_phase(self) -> bool:
        """Whether some phase takes actions at given states (the paper's take states)."""
        return any(phase.demonstration == "actions" for phase in self.phases)

    def trials_before(self, number: int) -> int:
        """How many trials the phases before phase ``number`` hold together."""
        return sum(phase.trials for phase in self.phases[: number - 1])

    def questionnaire(self, name: str) -> QuestionnaireDesign | None:
        """The enabled questionnaire called ``name``, if there is one."""
        return next((q for q in self.questionnaires if q.name == name), None)

    def questionnaires_after(self, phases_done: int) -> tuple[QuestionnaireDesign, ...]:
        """The questionnaires asked once ``phases_done`` phases are submitted, in order."""
        return tuple(q for q in self.questionnaires if q.place(self.phases_total) == phases_done)

    @property
    def has_end_questionnaires(self) -> bool:
        return bool(self.questionnaires_after(self.phases_total))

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

    def outcome_template(self, outcome: Outcome) -> str | None:
        """Where ``outcome`` sends the participant, ``{completion_code}`` still in it."""
        if outcome == "completed" and self.completion_url is not None:
            return self.completion_url
        return self.completion.template(outcome)

    def outcome_link(self, outcome: Outcome, completion_code: str | None = None) -> str | None:
        """The recruiter's link for ``outcome``, with the participant's code filled in."""
        template = self.outcome_template(outcome)
        if template is None or completion_code is None:
            return template
        return template.replace(PARTICIPANT_CODE_FIELD, completion_code)

    def session_end(self, session: int) -> SessionEnd | None:
        """The recruiter's code and link for the end of ``session``, one another follows."""
        return self.completion.session_end(session)

    def completion_link(self, completion_code: str) -> str | None:
        return self.outcome_link("completed", completion_code)

    @property
    def contact(self) -> str | None:
        """Who participants can contact about the study (``[consent] contact``), if anyone."""
        return self.consent.contact


def _session_end_problem(number: int, sessions_total: int) -> str:
    if sessions_total == 1:
        return "the study runs in one sitting (no [[sessions]]): its end is [completion] completed"
    return (
        f"must name a session that another follows (1..{sessions_total - 1}), got {number}; "
        f"the end of the last session, {sessions_total}, is [completion] completed"
    )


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


def _robot_problems(design: StudyDesign) -> list[Problem]:
    """What of the study the robot cannot do: an unknown robot or skill, a skill of another
    robot, Theta* of the wrong shape, a start it cannot take, N < s, an unreachable domain.
    The first problem found ends the check (a wrong robot makes the rest meaningless)."""
    # Imported here so that reading a design does not load numpy until a file is checked.
    from app.teaching import SKILLS, get_robot

    try:
        robot = get_robot(design.robot)
    except KeyError as exc:
        return [(("robot",), exc.args[0])]
    defined = {table.name: (index, table) for index, table in enumerate(design.skill_tables)}
    for position, name in enumerate(design.skills):
        place = defined.get(name)
        if place is not None and name in SKILLS:
            return [
                (
                    ("skills", position, "name"),
                    f"{name!r} is a built-in skill; a skill of the study's own needs a name "
                    "of its own (or name the built-in one alone)",
                )
            ]
        if place is not None and place[1].robot not in (None, design.robot):
            return [
                (
                    ("skills", position, "robot"),
                    f"{name!r} is a skill of the {place[1].robot}; this study's robot is the "
                    f"{design.robot}",
                )
            ]
        if place is None and name not in SKILLS:
            known = ", ".join(sorted(SKILLS))
            return [
                (
                    ("skills",),
                    f"unknown skill {name!r}; built-in skills: {known} (a skill of the study's "
                    "own is a [[skills]] table with its theta)",
                )
            ]
        try:
            skill = design.skill(name)
        except LocatedError as exc:
            return [(("skills", position, *exc.loc), str(exc))]
        if skill.robot != design.robot:
            return [
                (
                    ("skills",),
                    f"{name!r} is a skill of the {skill.robot}; this study's robot is the "
                    f"{design.robot} (robot = {skill.robot!r} teaches it)",
                )
            ]
    if design.points_per_trial < robot.n_features:
        return [
            (
                ("points_per_trial",),
                f"the {robot.name} needs at least s = {robot.n_features} via points per trial "
                f"to identify Theta, got {design.points_per_trial}",
            )
        ]
    problems = list(domain_problems(robot, design.v_max, design.domain))
    if problems:
        return problems
    return list(robot_phase_problems(design.phases, robot, design.via_domain))


_TABLE_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")
_KEY_LINE = re.compile(r"^\s*([A-Za-z0-9_\-]+)\s*=")


def _table_path(names: list[str], counts: dict[tuple[int | str, ...], int]) -> tuple:
    """The location of a table header ``[a.b]`` or ``[[a.b]]``: each array of tables on the
    way is taken at its latest element, as TOML nests ``[[questionnaires.items]]`` in the
    ``[[questionnaires]]`` above it."""
    path: tuple[int | str, ...] = ()
    for name in names:
        path += (name,)
        if path in counts:
            path += (counts[path],)
    return path


def _line_of(text: str, loc: tuple[int | str, ...]) -> int | None:
    """The 1-based line of the key at ``loc`` (a pydantic error location) in TOML ``text``.

    tomllib keeps no positions, so this follows the shapes a study file uses: top-level
    ``key = value`` lines and tables such as ``[[phases]]``, ``[completion]`` or
    ``[[questionnaires.items]]``; anything else falls back to the line of the nearest
    enclosing table or top-level key.
    """
    if not loc:
        return None
    top_keys: dict[str, int] = {}
    tables: dict[tuple[int | str, ...], tuple[int, dict[str, int]]] = {}
    counts: dict[tuple[int | str, ...], int] = {}  # array of tables -> its latest index
    current: tuple[int | str, ...] | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        header = _TABLE_HEADER.match(line)
        if header:
            names = [part.strip() for part in header.group(2).split(".")]
            path = (*_table_path(names[:-1], counts), names[-1])
            if header.group(1) == "[[":
                counts[path] = counts.get(path, -1) + 1
                path += (counts[path],)
            tables[path] = (number, {})
            current = path
            continue
        key = _KEY_LINE.match(line)
        if not key:
            continue
        keys = top_keys if current is None else tables[current][1]
        keys.setdefault(key.group(1), number)
    for length in range(len(loc), 0, -1):
        if (table := tables.get(tuple(loc[:length]))) is not None:
            header_line, keys = table
            if length < len(loc) and str(loc[length]) in keys:
                return keys[str(loc[length])]
            return header_line
    if str(loc[0]) in top_keys:
        return top_keys[str(loc[0])]
    return next((line for path, (line, _) in tables.items() if path[0] == loc[0]), None)


def _without_item_kinds(loc: tuple[int | str, ...]) -> tuple[int | str, ...]:
    """``loc`` without the tag pydantic puts after an item's index (``items[1].likert``)."""
    return tuple(
        part
        for position, part in enumerate(loc)
        if not (
            part in ITEM_KINDS
            and position >= 2
            and isinstance(loc[position - 1], int)
            and loc[position - 2] == "items"
        )
    )


def _describe(loc: tuple[int | str, ...]) -> str:
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def parse_design(
    text: str, source: str = "<study file>", base_dir: Path | None = None
) -> StudyDesign:
    """Validate the TOML ``text`` of a study file; DesignError names the key and line.

    Files the study names (the instruction video) are looked for in ``base_dir``, the study
    file's folder (the working directory when None).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"{source}: not valid TOML: {exc}") from None
    try:
        design = StudyDesign.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as exc:
        error = exc.errors()[0]
        cause = error.get("ctx", {}).get("error")
        if isinstance(cause, _InvalidAt):
            loc = cause.loc
        elif isinstance(cause, PhaseInvalid):
            loc = (*error["loc"], *cause.key)
        else:
            loc = _without_item_kinds(error["loc"])
        message = error["msg"].removeprefix("Value error, ")
        raise _located(text, source, loc, message) from None
    for loc, message in _robot_problems(design):
        raise _located(text, source, loc, message)
    return design


def _located(text: str, source: str, loc: tuple[int | str, ...], message: str) -> DesignError:
    """The error ``message`` about the key at ``loc``, with the key and its line."""
    line = _line_of(text, loc)
    where = f"{source}, line {line}" if line else source
    return DesignError(f"{where}: {_describe(loc)}: {message}")


def load_design(path: Path | str) -> StudyDesign:
    """Read and validate a study file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DesignError(f"cannot read study file {path}: {exc.strerror}") from None
    return parse_design(text, source=str(path), base_dir=path.parent)


def design_from_settings(study_file: Path | None) -> StudyDesign:
    """The study named by ``TEACHLAB_STUDY_FILE``, or the paper's when it is unset."""
    return default_design() if study_file is None else load_design(study_file)
