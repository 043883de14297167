"""The dashboard's words about the study's own design: the protocol's footnote and what the
|det Phibar| chart says where it has nothing to draw.

The paper's design (every phase one trial of chosen states, the score the only feedback) keeps
its footnote as it has always read. A design beyond it (SPEC section 7) is described phase
kind by phase kind: what the participant demonstrates (via points they choose, or actions at
the states the study gives), how many per trial, the noise (the learner gets an actions
trial's actions as set, without noise) and the trials per phase.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

from app.design import StudyDesign
from app.phase_design import PhaseDesign

#: What the dashboard says in place of the |det Phibar| chart when no trial can have the index.
NO_INDEX_OF_ACTIONS = (
    "|det Φ̄| is not reported in this study: its participants set actions at states the "
    "study gives, so the states are the study's, not the participants' choice."
)
#: What it says while no trial of chosen states has been submitted, in a study that has some.
NO_STATES_YET = "No submissions of chosen states yet"
#: The chart's own sentence for the paper's design.
NO_SUBMISSIONS_YET = "No submissions yet"


def _phase_list(numbers: Sequence[int]) -> str:
    return ", ".join(f"P{number}" for number in numbers)


def _plural(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _box(design: StudyDesign) -> str:
    """The velocities a via point may have."""
    if design.robot == "pendulum":
        return f"velocity box ±{design.v_max} rad/s"
    return f"the {design.robot}, velocities ±{design.v_max} m/s"


def _states_part(design: StudyDesign) -> str:
    return (
        f"{_plural(design.points_per_trial, 'via point')} per trial chosen by the participant, "
        f"noise σ = {design.sigma} on the teacher's actions, {_box(design)}"
    )


def _actions_part(design: StudyDesign, phase: PhaseDesign) -> str:
    robot = design.robot_model
    return (
        f"actions set by the participant at {_plural(len(phase.given_states or ()), 'given state')}"
        f" per trial, |{robot.action_symbol}| ≤ {phase.action_bound:g} {robot.action_unit}, "
        "no noise (the learner gets the actions as set)"
    )


def _trials_part(phases: Sequence[PhaseDesign]) -> str:
    """``1 trial per phase``, or the usual count and the phases that differ from it."""
    counts = Counter(phase.trials for phase in phases)
    usual = max(counts, key=lambda trials: (counts[trials], -trials))
    others = [
        f"{phase.trials} in P{number}"
        for number, phase in enumerate(phases, start=1)
        if phase.trials != usual
    ]
    return ", ".join([f"{_plural(usual, 'trial')} per phase", *others])


def design_note(design: StudyDesign) -> str:
    """The footnote under the protocol table: the demonstrations, noise and trials."""
    if not any(phase.beyond_the_paper for phase in design.phases):
        return (
            f"Noise σ = {design.sigma} · {design.points_per_trial} via points per trial · "
            f"{_box(design)} · blocks of {design.block_size}"
        )
    # Phases of the same kind, given states and bound share one description.
    kinds: dict[str, list[int]] = {}
    for number, phase in enumerate(design.phases, start=1):
        part = (
            _states_part(design)
            if phase.demonstration == "states"
            else _actions_part(design, phase)
        )
        kinds.setdefault(part, []).append(number)
    parts = [
        part if len(kinds) == 1 else f"{_phase_list(numbers)}: {part}"
        for part, numbers in kinds.items()
    ]
    described = "; ".join(parts)
    return (
        f"{described[0].upper()}{described[1:]} · {_trials_part(design.phases)} · "
        f"blocks of {design.block_size}"
    )


def index_not_reported(design: StudyDesign) -> str | None:
    """Why the study has no |det Phibar| chart (SPEC section 7: the index scores chosen
    states, which an actions trial has none of); None when a phase has chosen states."""
    if any(phase.demonstration == "states" for phase in design.phases):
        return None
    return NO_INDEX_OF_ACTIONS


def index_chart_empty_text(design: StudyDesign) -> str:
    """What the |det Phibar| chart says while it has no mark to draw."""
    if any(phase.demonstration == "actions" for phase in design.phases):
        return NO_STATES_YET
    return NO_SUBMISSIONS_YET


def index_chart_caption(design: StudyDesign) -> str | None:
    """A line under the |det Phibar| chart of a study with both kinds of phase: which phases
    have no index. None when every phase is of one kind."""
    actions = [n for n, p in enumerate(design.phases, start=1) if p.demonstration == "actions"]
    if not actions or len(actions) == len(design.phases):
        return None
    return (
        f"{_phase_list(actions)}: actions at the study's given states, so no |det Φ̄| "
        "(the states are not the participant's choice)."
    )
