"""The inputs and the data of an actions trial's page (SPEC 7): the action at each given
state, the pendulum's torque u on a range input, the arm's force (fx, fy) on two number
inputs, in steps of ACTION_STEP within the phase's bound (u_max, F_max).

The page's data is what the server knows of the trial: the given states, the bound, the
actions as last saved (the drafts) and, only where the trial gives the optimal action, the
actions the participant confirmed with the optimal action shown beside each. A trial
without that feedback carries no optimal action, not even an empty list of them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from app.schemas import ParticipantState

# A tenth of a newton metre (pendulum) or newton (arm): finer than a participant can tell
# apart on the drawing, and a bound of 20 is still 400 presses of an arrow key away from
# the other end (PageUp and PageDown move a tenth of the range).
ACTION_STEP = 0.1

# An action in the API's form: the pendulum's torque u, or the arm's {"fx", "fy"}.
ApiAction = float | dict[str, float]


@dataclass(frozen=True)
class ActionInputs:
    """The bound and the step of the action inputs of one trial."""

    bound: float
    step: float = ACTION_STEP

    @classmethod
    def of(cls, state: ParticipantState) -> ActionInputs:
        if state.action_bound is None:
            raise ValueError(f"phase {state.phase} is not an actions trial: it has no bound")
        return cls(bound=state.action_bound)


@dataclass(frozen=True)
class ConfirmedAction:
    """An action confirmed at given state ``index`` (0-based) and the optimal one there."""

    index: int
    action: ApiAction
    optimal: ApiAction


def api_action(row: Sequence[float], action_names: Sequence[str]) -> ApiAction:
    """A row of the robot's outputs as the API writes an action."""
    if len(action_names) == 1:
        return float(row[0])
    return {name: float(value) for name, value in zip(action_names, row, strict=True)}


def actions_trial_data(
    state: ParticipantState, confirmed: Sequence[ConfirmedAction] | None
) -> dict[str, Any]:
    """The page's JSON of the trial. ``confirmed`` is None where the trial does not give
    the optimal action, and then the data has no ``confirmed`` key at all."""
    given: Sequence[Mapping[str, float]] = state.given_states or []
    drafts: list[Any] = list(state.draft_actions or [])
    # One entry per given state: the saved action, or null where none was set yet.
    drafts = (drafts + [None] * len(given))[: len(given)]
    data: dict[str, Any] = {
        "given_states": [dict(point) for point in given],
        "bound": state.action_bound,
        "step": ACTION_STEP,
        "actions": drafts,
    }
    if confirmed is not None:
        data["confirmed"] = [
            {"index": c.index, "action": c.action, "optimal": c.optimal} for c in confirmed
        ]
    return data
