"""Compile every robot's numba kernels into numba's on-disk cache, once, before the tests.

numba keeps the cache beside the source (app/teaching/robots/__pycache__), keyed by its
own version: a fresh clone has none, and each venv (the floors' older numba, the newest)
compiles again. Without this step the two pytest workers and the servers they start
would compile the same kernels at once at the start of a run, on two cores.
"""

from __future__ import annotations

import time

from app.teaching import SKILLS, get_robot, target_rollout


def compile_kernels() -> float:
    """Run each skill's rollouts once (serial, batch, the stored states); CPU seconds."""
    start = time.process_time()
    for skill in SKILLS.values():
        robot = get_robot(skill.robot)
        target = target_rollout(skill)
        theta = skill.theta_star_matrix
        robot.rollout_rmse(theta, target)
        robot.batch_rmse(theta[None], target)
        robot.simulate(theta, skill.x0, skill.duration)
    return time.process_time() - start


if __name__ == "__main__":
    print(f"scripts/test: the robots' kernels compiled or loaded in {compile_kernels():.1f} s CPU")
