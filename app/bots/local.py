"""The study protocol in-process, on the science core alone: the pilot's fast path.

A calibration needs hundreds of pilots; over HTTP each costs seconds of web and database
work that the statistics do not depend on. This module runs the same bot loop
(:func:`app.bots.session.take_part`) against an in-memory copy of the protocol: the phases
and guidance of the study design, the score only in guided trials, noise eps ~ N(0, sigma)
from each participant's own generator. The results are those of
``app.teaching.evaluate_demonstration``, what the server stores, computed for a whole pilot
at once (:func:`evaluate_submissions`: the learnt controllers of a skill are rolled out
together by ``app.teaching.batch_rmse``, about ten times faster). Groups follow the
server's permuted blocks (``app.services.protocol.block_groups``) in order of arrival, so a
pilot in-process against the app with the same assignment seed puts every bot in the same
group and stores the same points.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from app.analysis.records import SubmissionRecord
from app.bots.session import ProtocolError, bot_seeds, take_part
from app.bots.teachers import Points, SliderBox, TeacherFactory, Trial
from app.design import StudyDesign
from app.services.protocol import block_groups
from app.teaching import (
    PendulumFeatures,
    RidgeLearner,
    abs_det_phibar,
    batch_rmse,
    downsample_rollout,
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


@dataclass(frozen=True)
class LocalSubmission:
    """A submission as the server receives it: who, which phase, the points and the noise."""

    participant_id: str
    group: str
    phase: int
    skill: str
    points: Points
    eps: np.ndarray


def evaluate_submissions(
    submissions: Sequence[LocalSubmission], v_max: float, lam: float = 1e-6
) -> list[SubmissionRecord]:
    """The records ``evaluate_demonstration`` gives each submission, rollouts batched per skill.

    As there: u = Phi^T theta* + eps, theta~ by ridge regression (eq. LipSolve), E_RMSE and
    the diverged flag of theta~'s rollout against the skill's target rollout.
    """
    features = PendulumFeatures()
    e_rmse = np.empty(len(submissions))
    diverged = np.empty(len(submissions), dtype=bool)
    for skill_name in {s.skill for s in submissions}:
        skill = get_skill(skill_name)
        theta_star = np.asarray(skill.theta_star, dtype=float)
        rows = [i for i, s in enumerate(submissions) if s.skill == skill_name]
        thetas = []
        for i in rows:
            F = features.transform(submissions[i].points)
            thetas.append(RidgeLearner(lam=lam).fit(F, F @ theta_star + submissions[i].eps).coef_)
        e_rmse[rows], diverged[rows] = batch_rmse(np.array(thetas), target_rollout(skill))
    return [
        SubmissionRecord(
            participant_id=s.participant_id,
            group=s.group,
            phase=s.phase,
            abs_det_phibar=abs_det_phibar(s.points, v_max),
            e_rmse=float(e_rmse[i]),
            diverged=bool(diverged[i]),
        )
        for i, s in enumerate(submissions)
    ]


class LocalSession:
    """One participant's session against the in-memory protocol; submissions go to ``received``."""

    def __init__(
        self,
        participant_id: str,
        group: str,
        design: StudyDesign,
        noise_rng: np.random.Generator,
        received: list[LocalSubmission],
    ) -> None:
        self._participant_id = participant_id
        self._group = group
        self._design = design
        self._noise_rng = noise_rng
        self._received = received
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
        self._received.append(
            LocalSubmission(
                participant_id=self._participant_id,
                group=self._group,
                phase=self._phase,
                skill=trial.skill,
                points=points,
                eps=self._noise_rng.normal(0.0, self._design.sigma, len(points)),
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
    received: list[LocalSubmission] = []

    async def everyone() -> None:
        for index, (teacher_seed, noise_seed) in enumerate(bot_seeds(seed, n_participants)):
            block, position = divmod(index, design.block_size)
            session = LocalSession(
                participant_id=f"bot-{index + 1}",
                group=block_groups(design.groups, design.block_size, seed, block)[position],
                design=design,
                noise_rng=np.random.default_rng(noise_seed),
                received=received,
            )
            await take_part(teacher(teacher_seed), session)
            if progress is not None:
                progress(1)

    asyncio.run(everyone())
    return evaluate_submissions(received, design.v_max)
