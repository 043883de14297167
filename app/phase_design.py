"""A phase of the study file: its skill, its trials, what is demonstrated and the feedback.

One ``[[phases]]`` table (SPEC section 7)::

    [[phases]]
    skill = "S1"
    trials = 8                              # default 1
    demonstration = "actions"               # or "states" (the paper's, the default)
    given_states = [{q = 0.5, qd = -1.0}, {q = -1.0, qd = 2.0}]   # actions only
    u_max = 20.0                            # the pendulum's torque bound; F_max for the arm
    replay_measure = "e_rmse"               # or "summary", or "none" (the default)
    [phases.feedback]
    target = ["optimal_action", "replay"]
    control = ["replay"]

``replay_measure`` is what the replay of the phase's trials says of the learnt movement
besides showing it: nothing, its E_RMSE, or a summary in words (:data:`REPLAY_MEASURES`);
only a phase whose feedback gives some group the replay may set it.

``guided_groups = ["target"]`` stays the paper's shorthand for ``score`` feedback. A table
gives one or the other, not both (two places saying who sees the score could disagree):
:class:`PhaseDesign` reads the shorthand into ``feedback``, so ``feedback`` always maps every
group with feedback to its kinds (``guided_groups`` stays as written, so that an error in it
names its key) and :attr:`PhaseDesign.score_groups` lists who may ask for the score. What
depends on the robot (the bound's key, the given states' coordinates and their domain) is
checked by :func:`robot_phase_problems`, once the robot is known.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Annotated, Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.comparison_design import Demonstration
from app.skill_design import FiniteNumber, Problem

if TYPE_CHECKING:
    from app.teaching import Domain, Robot

GroupName = Annotated[str, Field(min_length=1, max_length=32, pattern=r"^[a-z][a-z0-9_]*$")]
FeedbackKind = Literal["score", "optimal_action", "replay"]
#: Every kind of feedback, in the order the API lists a participant's.
FEEDBACK_KINDS: tuple[FeedbackKind, ...] = get_args(FeedbackKind)
#: The demonstration each kind of feedback needs (SPEC section 7): the score rates chosen
#: states, the optimal action is shown beside a set one; the replay follows any submission.
FEEDBACK_DEMONSTRATIONS: dict[FeedbackKind, frozenset[Demonstration]] = {
    "score": frozenset({"states"}),
    "optimal_action": frozenset({"actions"}),
    "replay": frozenset({"states", "actions"}),
}
#: The key of the action's bound in an actions phase, by robot: the pendulum's torque u, the
#: arm's force F.
ACTION_BOUND_KEYS: dict[str, str] = {"pendulum": "u_max", "arm": "F_max"}
#: What the replay says of the learnt movement: nothing (the default), the trial's E_RMSE,
#: or a summary in words of how close it comes (app/services/replay.py).
ReplayMeasure = Literal["none", "e_rmse", "summary"]
REPLAY_MEASURES: tuple[ReplayMeasure, ...] = get_args(ReplayMeasure)
MAX_TRIALS = 100


class PhaseInvalid(ValueError):
    """A phase table that is inconsistent at its key ``key`` (pydantic would name none)."""

    def __init__(self, key: tuple[int | str, ...], message: str) -> None:
        super().__init__(message)
        self.key = key


class PhaseDesign(BaseModel):
    """One ``[[phases]]`` table: the skill, its trials, the demonstration and the feedback."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    skill: str = Field(min_length=1)
    trials: int = Field(default=1, ge=1, le=MAX_TRIALS)
    demonstration: Demonstration = "states"
    given_states: tuple[dict[str, FiniteNumber], ...] | None = Field(default=None, min_length=1)
    u_max: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    F_max: float | None = Field(default=None, gt=0.0, allow_inf_nan=False)
    guided_groups: tuple[GroupName, ...] = ()
    feedback: dict[GroupName, tuple[FeedbackKind, ...]] = Field(default_factory=dict)
    replay_measure: ReplayMeasure = "none"

    @model_validator(mode="before")
    @classmethod
    def _one_way_to_give_the_score(cls, data: Any) -> Any:
        """``guided_groups`` and ``[phases.feedback]`` read into each other."""
        if not isinstance(data, dict):
            return data
        if "feedback" not in data:
            guided = data.get("guided_groups")
            if not isinstance(guided, list | tuple):
                return data
            if guided and data.get("demonstration") == "actions":
                raise PhaseInvalid(
                    ("guided_groups",),
                    "guided_groups gives the score, which rates chosen states: it needs "
                    'demonstration = "states"',
                )
            return {**data, "feedback": {group: ("score",) for group in guided}}
        if "guided_groups" in data:
            raise PhaseInvalid(
                ("guided_groups",),
                "give either guided_groups (the shorthand for score) or [phases.feedback], "
                'not both: write score in [phases.feedback], e.g. target = ["score"]',
            )
        feedback = data["feedback"]
        if not isinstance(feedback, dict):
            return data
        # Every group with nothing is left out, so that "no feedback" has one form.
        return {**data, "feedback": {g: kinds for g, kinds in feedback.items() if kinds != []}}

    @model_validator(mode="after")
    def _fits_its_demonstration(self) -> PhaseDesign:
        bounds = [key for key in ACTION_BOUND_KEYS.values() if getattr(self, key) is not None]
        if self.demonstration == "states":
            if self.given_states is not None:
                raise PhaseInvalid(
                    ("given_states",),
                    'given_states are for demonstration = "actions"; in a states phase the '
                    "participant chooses the states",
                )
            if bounds:
                raise PhaseInvalid(
                    (bounds[0],),
                    f'{bounds[0]} bounds the actions of demonstration = "actions"; a states '
                    "phase has none",
                )
        else:
            if self.given_states is None:
                raise PhaseInvalid(
                    ("demonstration",),
                    'demonstration = "actions" needs given_states, the states at which the '
                    "participant sets the action",
                )
            if not bounds:
                raise PhaseInvalid(
                    ("demonstration",),
                    'demonstration = "actions" needs the action\'s bound: u_max (pendulum) or '
                    "F_max (arm)",
                )
            if len(bounds) > 1:
                raise PhaseInvalid((bounds[1],), "give one action bound: u_max or F_max")
        for group, kinds in self.feedback.items():
            if len(set(kinds)) != len(kinds):
                raise PhaseInvalid(
                    ("feedback", group), f"feedback kinds must be distinct, got {list(kinds)}"
                )
            for kind in kinds:
                if self.demonstration not in FEEDBACK_DEMONSTRATIONS[kind]:
                    needs = " or ".join(sorted(FEEDBACK_DEMONSTRATIONS[kind]))
                    raise PhaseInvalid(
                        ("feedback", group),
                        f"feedback {kind!r} needs demonstration = {needs!r}; this phase's is "
                        f"{self.demonstration!r}",
                    )
        if self.replay_measure != "none" and not any(
            "replay" in kinds for kinds in self.feedback.values()
        ):
            raise PhaseInvalid(
                ("replay_measure",),
                "replay_measure sets what the replay says of the learnt movement, but no group "
                'gets the replay in this phase: add "replay" to [phases.feedback] or leave '
                "replay_measure out",
            )
        return self

    @property
    def score_groups(self) -> tuple[str, ...]:
        """The groups that may ask for the score (``guided_groups``, or ``score`` given in
        ``[phases.feedback]``)."""
        return tuple(group for group, kinds in self.feedback.items() if "score" in kinds)

    @property
    def action_bound(self) -> float | None:
        """The bound of the participant's actions (u_max or F_max); None in a states phase."""
        return self.u_max if self.u_max is not None else self.F_max

    @property
    def beyond_the_paper(self) -> bool:
        """Whether the phase uses anything the paper's phases do not: several trials, actions,
        or feedback other than the score."""
        kinds = {kind for group_kinds in self.feedback.values() for kind in group_kinds}
        return self.trials > 1 or self.demonstration != "states" or bool(kinds - {"score"})

    def feedback_of(self, group: str) -> tuple[FeedbackKind, ...]:
        """The kinds of feedback ``group`` gets in every trial of this phase, in file order."""
        return self.feedback.get(group, ())


def robot_phase_problems(
    phases: tuple[PhaseDesign, ...], robot: Robot, domain: Domain
) -> Iterator[Problem]:
    """What of the phases the study's robot cannot do: the other robot's action bound, a
    given state without the robot's coordinates or outside the via-point domain, fewer given
    states than the robot's s (Theta could not be identified)."""
    bound_key = ACTION_BOUND_KEYS.get(robot.name)
    names = robot.coordinate_names
    for index, phase in enumerate(phases):
        for key in ACTION_BOUND_KEYS.values():
            if key != bound_key and getattr(phase, key) is not None:
                yield (
                    ("phases", index, key),
                    f"{key} is not the {robot.name}'s action bound; write {bound_key}",
                )
        states = phase.given_states or ()
        for position, state in enumerate(states):
            where = ("phases", index, "given_states", position)
            if set(state) != set(names):
                yield (
                    where,
                    f"a given state of the {robot.name} gives {', '.join(names)}, got "
                    f"{', '.join(state) or 'nothing'}",
                )
                continue
            reason = robot.violation([state[name] for name in names], domain)
            if reason is not None:
                yield (where, f"given state {position + 1} is outside the domain: {reason}")
        if states and len(states) < robot.n_features:
            yield (
                ("phases", index, "given_states"),
                f"the {robot.name} needs at least s = {robot.n_features} given states to "
                f"identify Theta, got {len(states)}",
            )
