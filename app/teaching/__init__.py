"""The science core: the learner robots (the pendulum, the two-link arm) and their machine
teacher.

Pure numpy/scipy (and numba for the rollouts); nothing here knows about HTTP or the
database, so a researcher can use it from a notebook::

    from app.teaching import get_skill, evaluate_demonstration
    result = evaluate_demonstration(get_skill("S1"), [(1.5, 4.0), (-1.5, 4.0)], [0.05, -0.1])
"""

from app.teaching.actions import (
    ActionDemonstrationResult,
    InvalidActions,
    action_error,
    clip_actions,
    evaluate_actions,
    learn_from_actions,
    optimal_action,
    optimal_actions,
    validate_actions,
)
from app.teaching.demonstration import DemonstrationResult, evaluate_demonstration, teacher_actions
from app.teaching.features import FeatureMap, PendulumFeatures
from app.teaching.learner import NotFittedError, RidgeLearner
from app.teaching.metrics import l2_error, rmse_error
from app.teaching.pendulum import (
    DIVERGENCE_BOUND,
    Rollout,
    batch_rmse,
    downsample_rollout,
    rollout_rmse,
    simulate_rollout,
    target_rollout,
)
from app.teaching.quality import (
    MachineTeacherOptimum,
    OptimalDemonstrations,
    abs_det_phibar,
    d_efficiency,
    expected_teaching_risk,
    machine_teacher_optimum,
    optimal_demonstrations,
    phibar_volume,
    teaching_index,
    teaching_score,
)
from app.teaching.robots import ROBOTS, Domain, Robot, get_robot
from app.teaching.skills import A1, A2, S1, S2, SKILLS, Skill, get_skill, register_skill

__all__ = [
    "A1",
    "A2",
    "DIVERGENCE_BOUND",
    "ROBOTS",
    "S1",
    "S2",
    "SKILLS",
    "ActionDemonstrationResult",
    "DemonstrationResult",
    "Domain",
    "FeatureMap",
    "InvalidActions",
    "MachineTeacherOptimum",
    "NotFittedError",
    "OptimalDemonstrations",
    "PendulumFeatures",
    "RidgeLearner",
    "Robot",
    "Rollout",
    "Skill",
    "abs_det_phibar",
    "action_error",
    "batch_rmse",
    "clip_actions",
    "d_efficiency",
    "downsample_rollout",
    "evaluate_actions",
    "evaluate_demonstration",
    "expected_teaching_risk",
    "get_robot",
    "get_skill",
    "l2_error",
    "learn_from_actions",
    "machine_teacher_optimum",
    "optimal_action",
    "optimal_actions",
    "optimal_demonstrations",
    "phibar_volume",
    "register_skill",
    "rmse_error",
    "rollout_rmse",
    "simulate_rollout",
    "target_rollout",
    "teacher_actions",
    "teaching_index",
    "teaching_score",
    "validate_actions",
]
