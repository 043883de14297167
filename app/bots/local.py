"""The study protocol in-process, on the science core alone: the pilot's fast path.

A calibration needs hundreds of pilots; over HTTP each costs seconds of web and database
work that the statistics do not depend on. This module runs the same bot loop
(:func:`app.bots.session.take_part`) against an in-memory copy of the protocol: the phases
and guidance of the study design, the score only in guided trials, noise eps ~ N(0, sigma)
from each participant's own generator and the results of
``app.teaching.evaluate_demonstration``, exactly what the server stores. Groups follow the
server's permuted blocks (``app.services.protocol.block_groups``) in order of arrival, so a
pilot in-process against the app with the same assignment seed puts every bot in the same
group and stores the same points.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from functools import lru_cache

import numpy as np

from app.analysis.records import SubmissionRecord
from app.bots.session import ProtocolError, bot_seeds, take_part
from app.bots.teachers import Points, SliderBox, TeacherFactory, Trial
from app.design import StudyDesign
from app.services.protocol import block_groups
from app.teaching import (
    downsample_rollout,
    evaluate_demonstration,
    get_skill,
    target_rollout,
    teaching_score,
)

PLAYBACK_FPS = 60
"""Frames per second of the target behaviour as the participant page plays it."""


@lru_cache(maxsize=32)
def playback(skill: str, fps: int = PLAYBACK_FPS) -> tuple[np.ndarray, np.ndarray]:
    """The target behaviour of ``skill`` as played back: frame times (M,) and states (M, 2)."""
    times, q, qd = downsample_rollout(target_rollout(get_skill(skill)), fps)
    return np.asarray(times, dtype=float), np.column_stack((q, qd))


def slider_box(design: StudyDesign) -> SliderBox:
    """The sliders of ``design``'s trials."""
    return SliderBox(q_range=design.q_range, qd_range=design.qd_range)


class LocalSession:
    """One participant's session against the in-memory protocol; results go to ``records``."""

    def __init__(
        self,
        participant_id: str,
        group: str,
        design: StudyDesign,
        noise_rng: np.random.Generator,
        records: list[SubmissionRecord],
    ) -> None:
        self._participant_id = participant_id
        self._group = group
        self._design = design
        self._noise_rng = noise_rng
        self._records = records
        self._box = slider_box(design)
        self._phase = 1

    async def next_trial(self) -> Trial | None:
        if self._phase > self._design.phases_total:
            return None
        skill = self._design.phase(self._phase).skill
        times, states = playback(skill)
        return Trial(
            phase=self._phase,
            skill=skill,
            guided=self._guided,
            n_points=self._design.points_per_trial,
            box=self._box,
            times=times,
            states=states,
        )

    async def score(self, points: Points) -> float:
        if not self._guided:
            raise ProtocolError(f"phase {self._phase} is not guided: no score")
        return teaching_score(points, v_max=self._design.v_max)

    async def submit(self, trial: Trial, points: Points) -> None:
        if trial.phase != self._phase:
            raise ProtocolError(f"submission for phase {trial.phase}, current is {self._phase}")
        eps = self._noise_rng.normal(0.0, self._design.sigma, len(points))
        result = evaluate_demonstration(
            get_skill(trial.skill), points, eps, v_max=self._design.v_max
        )
        self._records.append(
            SubmissionRecord(
                participant_id=self._participant_id,
                group=self._group,
                phase=self._phase,
                abs_det_phibar=result.abs_det_phibar,
                e_rmse=result.e_rmse,
                diverged=result.diverged,
            )
        )
        self._phase += 1

    @property
    def _guided(self) -> bool:
        return self._design.is_guided(self._phase, self._group)


def run_local_pilot(
    teacher: TeacherFactory,
    n_participants: int,
    seed: int,
    design: StudyDesign,
    progress: Callable[[int], None] | None = None,
) -> list[SubmissionRecord]:
    """Take ``n_participants`` bots made by ``teacher`` through ``design`` in-process.

    ``seed`` seeds the group assignment and, through spawned children (:func:`bot_seeds`),
    every bot's teacher and noise, so the returned submission records are a function of the
    arguments.
    """
    records: list[SubmissionRecord] = []

    async def everyone() -> None:
        for index, (teacher_seed, noise_seed) in enumerate(bot_seeds(seed, n_participants)):
            block, position = divmod(index, design.block_size)
            session = LocalSession(
                participant_id=f"bot-{index + 1}",
                group=block_groups(design.groups, design.block_size, seed, block)[position],
                design=design,
                noise_rng=np.random.default_rng(noise_seed),
                records=records,
            )
            await take_part(teacher(teacher_seed), session)
            if progress is not None:
                progress(1)

    asyncio.run(everyone())
    return records
