"""The science core: the pendulum learner robot and its machine teacher.

Pure numpy/scipy (and numba for the rollouts); nothing here knows about HTTP or the
database, so a researcher can use it from a notebook::

    from app.teaching import get_skill, evaluate_demonstration
    result = evaluate_demonstration(get_skill("S1"), [(1.5, 4.0), (-1.5, 4.0)], [0.05, -0.1])
"""

from app.teaching.demonstration import DemonstrationResult, evaluate_demonstration, teacher_actions
from app.teaching.features import FeatureMap, PendulumFeatures
from app.teaching.learner import RidgeLearner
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
    OptimalDemonstrations,
    abs_det_phibar,
    expected_teaching_risk,
    optimal_demonstrations,
    teaching_score,
)
from app.teaching.skills import S1, S2, SKILLS, Skill, get_skill, register_skill

__all__ = [
    "DIVERGENCE_BOUND",
    "S1",
    "S2",
    "SKILLS",
    "DemonstrationResult",
    "FeatureMap",
    "OptimalDemonstrations",
    "PendulumFeatures",
    "RidgeLearner",
    "Rollout",
    "Skill",
    "abs_det_phibar",
    "batch_rmse",
    "downsample_rollout",
    "evaluate_demonstration",
    "expected_teaching_risk",
    "get_skill",
    "l2_error",
    "optimal_demonstrations",
    "register_skill",
    "rmse_error",
    "rollout_rmse",
    "simulate_rollout",
    "target_rollout",
    "teacher_actions",
    "teaching_score",
]
