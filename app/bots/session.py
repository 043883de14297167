"""One simulated participant's way through the study, whatever carries it.

:func:`take_part` is the bot's side of the protocol; a :class:`StudySession` is the study's
side: over HTTP against the real app (:mod:`app.bots.http`) or in-process with the science
core (:mod:`app.bots.local`, the fast path of the calibration benchmark). Both run the same
loop, so the fast path cannot drift from what the pilot does over HTTP.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from functools import partial
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.bots.teachers import Action, ActionTrial, Points, Teacher, Trial

RevealOptimal = Callable[[int, Action], Awaitable[ArrayLike]]
"""Records the confirmed action at given state ``index`` and answers the optimal action
there: ``POST /api/participants/me/optimal-action`` over HTTP."""


class ProtocolError(RuntimeError):
    """The study refused a step (e.g. a score request outside a guided trial: HTTP 409)."""


class StudySession(Protocol):
    """A participant's session in a study, after consent."""

    async def next_trial(self) -> Trial | ActionTrial | None:
        """The current trial (of chosen states, or of actions at given states), or None when
        the study is completed."""
        ...

    async def score(self, points: Points) -> float:
        """The score of ``points``; ProtocolError outside a guided trial."""
        ...

    async def submit(self, trial: Trial, points: Points) -> None:
        """Submit the one set of points of ``trial``."""
        ...

    async def reveal(self, trial: ActionTrial, index: int, action: Action) -> ArrayLike:
        """Confirm ``action`` at given state ``index`` of ``trial`` and get the optimal action
        there; ProtocolError where the trial does not show it."""
        ...

    async def submit_actions(self, trial: ActionTrial, actions: NDArray[np.float64]) -> None:
        """Submit the actions of ``trial``, one row per given state."""
        ...


async def take_part(teacher: Teacher, session: StudySession) -> int:
    """Take ``teacher`` through every trial of ``session``; returns the score checks made.

    The score is asked for only in a guided trial, and only as often as the teacher's
    search asks. In an actions trial the teacher sets an action at each given state
    (:func:`give_actions`), confirming each where the trial shows the optimal action.
    """
    checks = 0
    while (trial := await session.next_trial()) is not None:
        if isinstance(trial, ActionTrial):
            reveal = partial(session.reveal, trial) if trial.shows_optimal_action else None
            actions = await give_actions(teacher, trial, reveal)
            await session.submit_actions(trial, actions)
            continue
        points = teacher.choose_points(trial)
        if trial.guided:
            search = teacher.refine(trial, points)
            while (candidate := search.ask()) is not None:
                search.tell(await session.score(candidate))
                checks += 1
            points = search.best_points
        await session.submit(trial, points)
    return checks


async def give_actions(
    teacher: Teacher, trial: ActionTrial, reveal: RevealOptimal | None = None
) -> NDArray[np.float64]:
    """The teacher's actions at every given state of ``trial``, in order, shape (N, m).

    Where the trial shows the optimal action, each action is confirmed through ``reveal``
    as soon as it is set, and the teacher is shown the answer before it moves to the next
    state; elsewhere ``reveal`` is never called. Then the teacher is told that the trial is
    over (a learner's knowledge decays between trials).

    Raises
    ------
    ValueError
        If the trial shows the optimal action and no ``reveal`` is given.
    """
    if trial.shows_optimal_action and reveal is None:
        raise ValueError("this trial shows the optimal action: give the reveal to ask for it")
    actions = []
    for index in range(trial.n_states):
        action = teacher.choose_action(trial, index)
        if trial.shows_optimal_action and reveal is not None:
            teacher.see_optimal_action(trial, index, await reveal(index, action))
        actions.append(action)
    teacher.finish_action_trial(trial)
    return np.array(actions, dtype=float).reshape(trial.n_states, trial.n_outputs)


def bot_seeds(
    seed: int, n_participants: int
) -> list[tuple[np.random.SeedSequence, np.random.SeedSequence]]:
    """The (teacher, noise) seeds of each bot of a pilot seeded with ``seed``.

    Both ways of running a pilot use these, so bot k has the same teacher in either.
    """
    pairs = [child.spawn(2) for child in np.random.SeedSequence(seed).spawn(n_participants)]
    return [(teacher, noise) for teacher, noise in pairs]
