"""One simulated participant's way through the study, whatever carries it.

:func:`take_part` is the bot's side of the protocol; a :class:`StudySession` is the study's
side: over HTTP against the real app (:mod:`app.bots.http`) or in-process with the science
core (:mod:`app.bots.local`, the fast path of the calibration benchmark). Both run the same
loop, so the fast path cannot drift from what the pilot does over HTTP.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from app.bots.teachers import Points, Teacher, Trial


class ProtocolError(RuntimeError):
    """The study refused a step (e.g. a score request outside a guided trial: HTTP 409)."""


class StudySession(Protocol):
    """A participant's session in a study, after consent."""

    async def next_trial(self) -> Trial | None:
        """The current phase's trial, or None when the study is completed."""
        ...

    async def score(self, points: Points) -> float:
        """The score of ``points``; ProtocolError outside a guided trial."""
        ...

    async def submit(self, trial: Trial, points: Points) -> None:
        """Submit the one set of points of ``trial``'s phase."""
        ...


async def take_part(teacher: Teacher, session: StudySession) -> int:
    """Take ``teacher`` through every phase of ``session``; returns the score checks made.

    The score is asked for only in a guided trial, and only as often as the teacher's
    search asks.
    """
    checks = 0
    while (trial := await session.next_trial()) is not None:
        points = teacher.choose_points(trial)
        if trial.guided:
            search = teacher.refine(trial, points)
            while (candidate := search.ask()) is not None:
                search.tell(await session.score(candidate))
                checks += 1
            points = search.best_points
        await session.submit(trial, points)
    return checks


def bot_seeds(
    seed: int, n_participants: int
) -> list[tuple[np.random.SeedSequence, np.random.SeedSequence]]:
    """The (teacher, noise) seeds of each bot of a pilot seeded with ``seed``.

    Both ways of running a pilot use these, so bot k has the same teacher in either.
    """
    pairs = [child.spawn(2) for child in np.random.SeedSequence(seed).spawn(n_participants)]
    return [(teacher, noise) for teacher, noise in pairs]
