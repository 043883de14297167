"""Everything a study's first request would otherwise wait for, done before the server serves.

The arm's score divides by the machine teacher's optimum, which a seeded multistart search
finds in seconds (tens of seconds on a busy machine), and every robot's first rollout loads
its compiled kernels. Both are cached per process: done at start, the first participant's
score check or submission costs what every later one does instead of hanging.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from app.design import StudyDesign
from app.teaching import evaluate_demonstration
from app.teaching.quality import machine_teacher_optimum

logger = logging.getLogger(__name__)


def prepare_study_science(design: StudyDesign) -> float:
    """Search the machine teacher's optimum of ``design``'s domain and run one demonstration
    of each of its skills (no noise, nothing stored), so the caches and the compiled kernels
    are ready; the seconds it took."""
    start = time.perf_counter()
    robot = design.robot_model
    domain = design.via_domain
    optimum = machine_teacher_optimum(robot.name, domain, design.points_per_trial)
    points = np.asarray(optimum.points, dtype=float)
    # The pendulum's noise is one number a point, another robot's a row of its outputs.
    shape = (len(points),) if robot.n_outputs == 1 else (len(points), robot.n_outputs)
    for name in dict.fromkeys(phase.skill for phase in design.phases):
        skill = design.skill(name)
        evaluate_demonstration(
            skill,
            points,
            np.zeros(shape),
            v_max=design.v_max,
            domain=None if skill.robot == "pendulum" else domain,
        )
    seconds = time.perf_counter() - start
    logger.info("study science ready in %.1f s (the %s's optimum and kernels)", seconds, robot.name)
    return seconds
