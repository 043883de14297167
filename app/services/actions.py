"""Actions trials (SPEC section 7, ``demonstration = "actions"``): checking the actions, the
optimal action revealed at a given state, and what a submission of actions must carry.

An action is a row of the robot's outputs here ([u] for the pendulum, [fx, fy] for the arm);
the routes turn the API's forms (a number, ``{"fx", "fy"}``) into rows and back.

The optimal action Theta* phi(x_i) is shown only where the participant's trial gives
``optimal_action`` feedback, and only after they confirmed their own action at that state:
the confirmed action is stored with the reveal (unique per participant, phase, trial and
state), cannot change afterwards, and the submission must carry it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime

import numpy as np
from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from app.design import PhaseDesign, StudyDesign
from app.models import OptimalActionReveal, Participant
from app.services.errors import Conflict, InvalidInput
from app.services.events import append_event
from app.services.protocol import (
    feedback_now,
    mark_seen,
    require_current_trial,
    resolve_trial,
)
from app.services.questionnaires import require_no_questionnaire_due
from app.services.sessions import require_session_open
from app.session_design import SessionPlan
from app.teaching import InvalidActions, optimal_actions, validate_actions

Action = Sequence[float]
"""One action as a row of the robot's outputs: (u,) for the pendulum, (fx, fy) for the arm."""


def given_states(phase: PhaseDesign, design: StudyDesign) -> list[list[float]]:
    """The phase's given states as rows in the robot's coordinate order."""
    names = design.coordinate_names
    return [[float(state[name]) for name in names] for state in phase.given_states or ()]


def checked_actions(
    actions: Sequence[Action], phase: PhaseDesign, design: StudyDesign, field: str = "actions"
) -> list[list[float]]:
    """``actions`` as rows, one per given state, each within the phase's bound; else the
    422 naming ``actions[i]`` and by how much it exceeds the bound."""
    bound = phase.action_bound
    assert bound is not None  # an actions phase has one (app.phase_design)
    try:
        rows = validate_actions(
            design.robot_model, [list(a) for a in actions], len(phase.given_states or ()), bound
        )
    except InvalidActions as error:
        at = field if error.index is None else f"{field}[{error.index}]"
        raise InvalidInput(at, str(error)) from None
    return [[float(value) for value in row] for row in rows]


def checked_draft_actions(
    actions: Sequence[Action | None], phase: PhaseDesign, design: StudyDesign
) -> list[list[float] | None]:
    """A draft's actions so far: at most one per given state, each set one (not None)
    within the bound."""
    count = len(phase.given_states or ())
    if len(actions) > count:
        raise InvalidInput("actions", f"at most {count} actions, one per given state")
    rows: list[list[float] | None] = []
    for index, action in enumerate(actions):
        if action is None:
            rows.append(None)
            continue
        rows.append(_checked_action(action, phase, design, f"actions[{index}]"))
    return rows


def _checked_action(
    action: Action, phase: PhaseDesign, design: StudyDesign, field: str
) -> list[float]:
    bound = phase.action_bound
    assert bound is not None
    try:
        (row,) = validate_actions(design.robot_model, [list(action)], 1, bound)
    except InvalidActions as error:
        # The one action's message names it "action 1"; the field says which it is.
        raise InvalidInput(field, str(error).replace("action 1", "the action", 1)) from None
    return [float(value) for value in row]


def require_actions_trial(phase_number: int, phase: PhaseDesign) -> None:
    if phase.demonstration != "actions":
        raise InvalidInput(
            "actions",
            f"phase {phase_number} asks for via points (demonstration = states), not actions",
        )


@dataclass(frozen=True)
class Reveal:
    index: int
    action: list[float]  # as confirmed (the first, on a repeat)
    optimal: list[float]


_REVEALS_OF_TRIAL = (
    select(OptimalActionReveal)
    .where(
        OptimalActionReveal.participant_id == bindparam("participant_id"),
        OptimalActionReveal.phase == bindparam("phase"),
        OptimalActionReveal.trial == bindparam("trial"),
    )
    .order_by(OptimalActionReveal.index)
)


def reveals_of_trial(
    session: Session, participant: Participant, phase: int, trial: int
) -> dict[int, OptimalActionReveal]:
    """The participant's reveals in a trial, by given-state index."""
    rows = session.scalars(
        _REVEALS_OF_TRIAL, {"participant_id": participant.id, "phase": phase, "trial": trial}
    )
    return {row.index: row for row in rows}


def reveal_optimal_action(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    *,
    phase: int,
    trial: int | None,
    index: int,
    action: Action,
    now: datetime,
) -> Reveal:
    """Record ``action`` as confirmed at given state ``index`` and give the optimal action
    there; commits.

    A repeat with the same action answers the same and changes nothing, also once the trial
    is over (its answer may have been lost); one with another action is a 409 that says
    which is kept. Otherwise only in the current trial, and only where it gives
    ``optimal_action`` feedback (409). ``participant`` was read in this writing transaction.
    """
    trial = resolve_trial(design, phase, trial)
    phase_design = design.phase(phase)
    if phase_design.demonstration != "actions":
        raise Conflict(f"phase {phase} takes via points: it shows no optimal action")
    count = len(phase_design.given_states or ())
    if not 0 <= index < count:
        raise InvalidInput(
            "index",
            f"must be in 0..{count - 1}: phase {phase} has {count} given states, got {index}",
        )
    row = _checked_action(action, phase_design, design, "action")
    existing = reveals_of_trial(session, participant, phase, trial).get(index)
    if existing is not None:
        if existing.action != row:
            raise Conflict(
                f"the action at given state {index} is already confirmed as {existing.action} "
                "and the optimal action shown: it cannot change"
            )
        session.commit()
        return Reveal(index, existing.action, existing.optimal)
    require_current_trial(participant, phase, trial)
    if "optimal_action" not in feedback_now(participant, design):
        raise Conflict(f"the optimal action is not shown in trial {trial} of phase {phase}")
    require_no_questionnaire_due(session, participant, design)
    require_session_open(session, participant, design)
    skill = design.skill(phase_design.skill)
    state = np.asarray([given_states(phase_design, design)[index]])
    optimal = [float(value) for value in optimal_actions(skill, state)[0]]
    visit = SessionPlan.of(design).session_of(phase)
    session.add(
        OptimalActionReveal(
            participant_id=participant.id,
            phase=phase,
            session=visit,
            trial=trial,
            index=index,
            action=row,
            optimal=optimal,
            revealed_at=now,
        )
    )
    append_event(
        session,
        participant_id=participant.id,
        kind="optimal_action_shown",
        phase=phase,
        payload={"trial": trial, "index": index, "action": row, "optimal": optimal},
        created_at=now,
    )
    mark_seen(session, participant, design, now)
    session.commit()
    return Reveal(index, row, optimal)


def require_confirmed_actions(
    session: Session,
    participant: Participant,
    design: StudyDesign,
    phase: int,
    trial: int,
    actions: list[list[float]],
) -> None:
    """In a trial that shows the optimal action, the submission carries the actions the
    participant confirmed, every one of them (409 naming the first that is not)."""
    if "optimal_action" not in design.feedback(phase, participant.group):
        return
    reveals = reveals_of_trial(session, participant, phase, trial)
    for index, action in enumerate(actions):
        reveal = reveals.get(index)
        if reveal is None:
            raise Conflict(
                f"actions[{index}] is not confirmed yet: confirm each action "
                "(POST /api/participants/me/optimal-action) before submitting"
            )
        if reveal.action != action:
            raise Conflict(
                f"actions[{index}] differs from the action confirmed at given state {index} "
                f"({reveal.action}); a confirmed action cannot change"
            )
