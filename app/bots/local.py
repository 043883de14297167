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
from numpy.typing import ArrayLike, NDArray

from app.analysis.records import SubmissionRecord
from app.bots.session import ProtocolError, bot_seeds, take_part
from app.bots.teachers import (
    Action,
    ActionTrial,
    Box,
    Points,
    SliderBox,
    TeacherFactory,
    Trial,
    WorkspaceBox,
)
from app.design import StudyDesign
from app.services.protocol import block_groups
from app.services.trials import points_score
from app.teaching import (
    PendulumFeatures,
    RidgeLearner,
    Skill,
    abs_det_phibar,
    batch_rmse,
    downsample_rollout,
    evaluate_actions,
    get_skill,
    phibar_volume,
    target_rollout,
)
from app.teaching.pendulum import frame_indices

PLAYBACK_FPS = 60
"""Frames per second of the target behaviour as the participant page plays it."""


@lru_cache(maxsize=32)
def playback(skill: Skill | str, fps: int = PLAYBACK_FPS) -> tuple[np.ndarray, np.ndarray]:
    """The target behaviour of ``skill`` as played back: frame times (M,) and states (M, n)
    in its robot's via-point coordinates ((q, qd) for the pendulum)."""
    taught = get_skill(skill) if isinstance(skill, str) else skill
    rollout = target_rollout(taught)
    if taught.robot == "pendulum":
        times, q, qd = downsample_rollout(rollout, fps)
        return np.asarray(times, dtype=float), np.column_stack((q, qd))
    frames = frame_indices(rollout, fps)
    return np.asarray(rollout.times[frames], dtype=float), np.asarray(rollout.states[frames])


def slider_box(design: StudyDesign) -> Box:
    """The via points' controls of ``design``'s trials: the pendulum's sliders, or the
    workspace of another robot."""
    if design.robot == "pendulum":
        return SliderBox(q_range=design.q_range, qd_range=design.qd_range)
    domain = design.via_domain
    return WorkspaceBox(
        robot=design.robot,
        names=domain.names,
        bounds=tuple(zip(domain.low, domain.high, strict=True)),
        max_reach=domain.max_reach,
    )


@dataclass(frozen=True)
class LocalSubmission:
    """A submission as the server receives it: who, which phase and trial, the points and
    the noise (in an actions trial: the given states and the actions, and no noise)."""

    participant_id: str
    group: str
    phase: int
    skill: str
    points: Points
    eps: np.ndarray
    trial: int = 1
    actions: np.ndarray | None = None


def evaluate_submissions(
    submissions: Sequence[LocalSubmission],
    v_max: float,
    lam: float = 1e-6,
    design: StudyDesign | None = None,
) -> list[SubmissionRecord]:
    """The records ``evaluate_demonstration`` gives each submission, rollouts batched per skill.

    As there: u = Phi^T theta* + eps, theta~ by ridge regression (eq. LipSolve), E_RMSE and
    the diverged flag of theta~'s rollout against the skill's target rollout. A ``design``
    of another robot than the pendulum is taught with its robot, skills and domain.
    """
    if any(s.actions is not None for s in submissions):
        if design is None:
            raise ValueError("submissions of actions are evaluated with their study design")
        return _evaluate_mixed(submissions, design, lam)
    if design is not None and design.robot != "pendulum":
        return _evaluate_robot_submissions(submissions, design, lam)
    features = PendulumFeatures()
    e_rmse = np.empty(len(submissions))
    e_l2 = np.empty(len(submissions))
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
        e_l2[rows] = np.linalg.norm(np.array(thetas) - theta_star, axis=1)
    return [
        SubmissionRecord(
            participant_id=s.participant_id,
            group=s.group,
            phase=s.phase,
            abs_det_phibar=abs_det_phibar(s.points, v_max),
            e_rmse=float(e_rmse[i]),
            diverged=bool(diverged[i]),
            e_l2=float(e_l2[i]),
            trial=s.trial,
        )
        for i, s in enumerate(submissions)
    ]


def _evaluate_mixed(
    submissions: Sequence[LocalSubmission], design: StudyDesign, lam: float
) -> list[SubmissionRecord]:
    """Submissions of a study with actions phases: the states ones batched as above, each
    actions one taught by ``evaluate_actions``, as the server does; in their order."""
    states = [s for s in submissions if s.actions is None]
    by_states = iter(evaluate_submissions(states, design.v_max, lam, design) if states else [])
    records = []
    for s in submissions:
        if s.actions is None:
            records.append(next(by_states))
            continue
        bound = design.phase(s.phase).action_bound
        assert bound is not None  # an actions phase has one
        result = evaluate_actions(
            design.skill(s.skill),
            s.points,
            s.actions,
            bound=bound,
            domain=design.via_domain,
            lam=lam,
        )
        records.append(
            SubmissionRecord(
                participant_id=s.participant_id,
                group=s.group,
                phase=s.phase,
                abs_det_phibar=result.abs_det_phibar,
                e_rmse=result.e_rmse,
                diverged=result.diverged,
                trial=s.trial,
                e_l2=result.e_l2,
                action_error=result.action_error,
            )
        )
    return records


def _evaluate_robot_submissions(
    submissions: Sequence[LocalSubmission], design: StudyDesign, lam: float
) -> list[SubmissionRecord]:
    """:func:`evaluate_submissions` for a robot with several outputs (the arm): ridge for
    each output row, U = Phi^T Theta*^T + eps, rollouts batched per skill."""
    robot, domain = design.robot_model, design.via_domain
    e_rmse = np.empty(len(submissions))
    diverged = np.empty(len(submissions), dtype=bool)
    for skill_name in {s.skill for s in submissions}:
        skill = design.skill(skill_name)
        theta_star = skill.theta_star_matrix
        rows = [i for i, s in enumerate(submissions) if s.skill == skill_name]
        thetas = []
        for i in rows:
            F = robot.features(submissions[i].points)
            U = F @ theta_star.T + submissions[i].eps
            thetas.append(RidgeLearner(lam=lam).fit(F, U).coef_)
        e_rmse[rows], diverged[rows] = robot.batch_rmse(np.array(thetas), target_rollout(skill))
    return [
        SubmissionRecord(
            participant_id=s.participant_id,
            group=s.group,
            phase=s.phase,
            abs_det_phibar=phibar_volume(robot, s.points, domain),
            e_rmse=float(e_rmse[i]),
            diverged=bool(diverged[i]),
            trial=s.trial,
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
        self._trial = 1

    async def next_trial(self) -> Trial | ActionTrial | None:
        if self._phase > self._design.phases_total:
            return None
        phase = self._design.phase(self._phase)
        skill = self._design.skill(phase.skill)
        if phase.demonstration == "actions":
            assert phase.action_bound is not None  # an actions phase has one
            names = self._design.coordinate_names
            return ActionTrial(
                phase=self._phase,
                trial=self._trial,
                skill=skill,
                given_states=np.array([[s[n] for n in names] for s in phase.given_states or ()]),
                bound=phase.action_bound,
                shows_optimal_action="optimal_action" in self._feedback,
            )
        times, states = playback(skill)
        return Trial(
            phase=self._phase,
            skill=phase.skill,
            guided="score" in self._feedback,
            n_points=self._design.points_per_trial,
            box=self._box,
            times=times,
            states=states,
            trial=self._trial,
        )

    async def score(self, points: Points) -> float:
        if "score" not in self._feedback:
            raise ProtocolError(f"phase {self._phase} is not guided: no score")
        return points_score(points, self._design)

    async def submit(self, trial: Trial, points: Points) -> None:
        self._require_current(trial.phase, trial.trial)
        self._received.append(
            LocalSubmission(
                participant_id=self._participant_id,
                group=self._group,
                phase=self._phase,
                skill=trial.skill,
                points=points,
                eps=self._noise_rng.normal(0.0, self._design.sigma, self._noise_shape(points)),
                trial=self._trial,
            )
        )
        self._advance()

    async def reveal(self, trial: ActionTrial, index: int, action: Action) -> ArrayLike:
        self._require_current(trial.phase, trial.trial)
        if "optimal_action" not in self._feedback:
            raise ProtocolError(
                f"trial {self._trial} of phase {self._phase} shows no optimal action"
            )
        return trial.optimal_action(index)

    async def submit_actions(self, trial: ActionTrial, actions: NDArray[np.float64]) -> None:
        self._require_current(trial.phase, trial.trial)
        self._received.append(
            LocalSubmission(
                participant_id=self._participant_id,
                group=self._group,
                phase=self._phase,
                skill=trial.skill.name,
                points=trial.given_states,
                eps=np.empty(0),
                trial=self._trial,
                actions=actions,
            )
        )
        self._advance()

    def _require_current(self, phase: int, trial: int) -> None:
        if (phase, trial) != (self._phase, self._trial):
            raise ProtocolError(
                f"submission for phase {phase} trial {trial}, current is phase {self._phase} "
                f"trial {self._trial}"
            )

    def _advance(self) -> None:
        """To the phase's next trial, else to trial 1 of the next phase (the server's walk)."""
        if self._trial < self._design.trials_of(self._phase):
            self._trial += 1
        else:
            self._phase, self._trial = self._phase + 1, 1

    def _noise_shape(self, points: Points) -> tuple[int, ...]:
        """One draw per point for the pendulum; one per point and output for another robot."""
        if self._design.robot == "pendulum":
            return (len(points),)
        return (len(points), self._design.robot_model.n_outputs)

    @property
    def _feedback(self) -> tuple[str, ...]:
        return self._design.feedback(self._phase, self._group)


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
    return evaluate_submissions(received, design.v_max, design=design)
