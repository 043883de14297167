"""Benchmark: the server CPU of a submission in actions mode against one in states mode
(issue 11: "A submission in actions mode costs no more server CPU than one in states mode").

For each robot (the paper's study, studies/arm.toml), on the same demonstrated states and as
the server computes them (the target rollout and, for the arm's states mode, the machine
teacher's optimum cached, as they are after a study's first request), time.process_time of:
- states mode, app/services/trials.py's path: ``validate_points``, ``draw_noise`` (the
  participant's noise stream) and ``evaluate_demonstration``;
- actions mode: ``evaluate_actions``, given the very actions the states mode teaches (so
  the same Theta~ and the same rollout: the difference is all in what each path does
  beyond it);
- the learnt rollout alone (``rollout_rmse``), which dominates both.
The three take turns batch by batch (each first in turn), and the figures are medians over
the batches, so that the load of the shared machine falls on all alike.

Run: .venv/bin/python bench/actions.py [--count 300]
"""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

import numpy as np

from app.design import StudyDesign, default_design, load_design
from app.services.trials import RIDGE_LAMBDA, draw_noise, validate_points
from app.teaching import (
    Robot,
    Rollout,
    Skill,
    clip_actions,
    evaluate_actions,
    evaluate_demonstration,
    machine_teacher_optimum,
    target_rollout,
)

STUDIES = Path(__file__).resolve().parents[1] / "studies"
BATCH = 10
"""Submissions timed together; the figures are medians over the batches."""
BOUNDS = {"pendulum": 45.0, "arm": 12.0}
"""u_max [N m] and F_max [N], above every skill's largest action on the default domains
(S2: 9.81 + 6.26 x 5 = 41.1; A1: |(2 + 4.5 + 0.8, 2 + 4.5 + 1.2)| = 10.6), so that the
actions mode teaches the states mode's noisy actions unchanged."""


def noisy_actions(design: StudyDesign, skill: Skill, points: np.ndarray, seed: int) -> np.ndarray:
    """The teacher's actions Theta* phi(x_i) + eps_i of the states path's noise stream."""
    eps = np.asarray(draw_noise(seed, 1, skill, points, design.sigma))
    clean = skill.robot_model.features(points) @ skill.theta_star_matrix.T
    actions: np.ndarray = clean + np.reshape(eps, clean.shape)
    return actions


def states_submission(design: StudyDesign, skill: Skill, points: np.ndarray, seed: int) -> None:
    """The states path of a submission (app/services/trials.py without its database)."""
    validate_points(points, design)
    noise = draw_noise(seed, 1, skill, points, design.sigma)
    evaluate_demonstration(
        skill,
        np.asarray(points, dtype=float),
        np.asarray(noise),
        v_max=design.v_max,
        lam=RIDGE_LAMBDA,
        domain=None if skill.robot == "pendulum" else design.via_domain,
    )


def actions_submission(
    design: StudyDesign, skill: Skill, points: np.ndarray, actions: np.ndarray
) -> None:
    """The actions path of a submission: evaluate_actions."""
    evaluate_actions(
        skill,
        points,
        actions,
        bound=BOUNDS[skill.robot],
        domain=design.via_domain,
        lam=RIDGE_LAMBDA,
    )


def bench_robot(design: StudyDesign, count: int) -> tuple[float, float, float]:
    """Median CPU seconds of a states and of an actions submission of ``design``'s first
    skill (the median
    over batches of ``BATCH``, robust to the shared machine's spikes), and of its learnt
    rollout alone."""
    skill = design.skill(design.phase(1).skill)
    robot, domain, n_points = skill.robot_model, design.via_domain, design.points_per_trial
    if skill.robot != "pendulum":
        machine_teacher_optimum(robot.name, domain, n_points)  # once per study, cached
    rng = np.random.default_rng(7)
    sets = [robot.sample_domain(rng, n_points, domain) for _ in range(count)]
    # The very actions the states mode teaches (clipping leaves them: the bounds are wide).
    actions = [noisy_actions(design, skill, points, index) for index, points in enumerate(sets)]
    assert all(np.array_equal(clip_actions(a, BOUNDS[skill.robot]), a) for a in actions)
    # Compile or load the kernels and fill the caches before the clock starts.
    states_submission(design, skill, sets[0], 0)
    actions_submission(design, skill, sets[0], actions[0])
    target = target_rollout(skill)
    batches: dict[str, list[float]] = {"states": [], "actions": [], "rollout": []}
    for first in range(0, count, BATCH):
        chunk = range(first, min(first + BATCH, count))
        runs = {
            "states": partial(_run_states, design, skill, sets, chunk),
            "actions": partial(_run_actions, design, skill, sets, actions, chunk),
            # The learnt rollout alone: what both paths spend beyond it is the difference.
            "rollout": partial(_run_rollouts, robot, skill.theta_star_matrix, target, chunk),
        }
        # Each goes first in turn, so that none pays for another's caches.
        shift = (first // BATCH) % len(runs)
        for mode in [*list(runs)[shift:], *list(runs)[:shift]]:
            start = time.process_time()
            runs[mode]()
            batches[mode].append((time.process_time() - start) / len(chunk))
    states_s, actions_s, rollout_s = (float(np.median(batches[m])) for m in batches)
    return states_s, actions_s, rollout_s


def _run_states(design: StudyDesign, skill: Skill, sets: list[np.ndarray], chunk: range) -> None:
    for index in chunk:
        states_submission(design, skill, sets[index], index)


def _run_actions(
    design: StudyDesign,
    skill: Skill,
    sets: list[np.ndarray],
    actions: list[np.ndarray],
    chunk: range,
) -> None:
    for index in chunk:
        actions_submission(design, skill, sets[index], actions[index])


def _run_rollouts(robot: Robot, theta: np.ndarray, target: Rollout, chunk: range) -> None:
    for _ in chunk:
        robot.rollout_rmse(theta, target)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=300)
    args = parser.parse_args()
    for design in (default_design(), load_design(STUDIES / "arm.toml")):
        states_s, actions_s, rollout_s = bench_robot(design, args.count)
        print(
            f"{design.robot}, {design.points_per_trial} states, per submission (median of "
            f"{args.count // BATCH} batches of {BATCH}): states mode {states_s * 1e3:.3f} ms "
            f"CPU, actions mode {actions_s * 1e3:.3f} ms CPU, ratio "
            f"{actions_s / states_s:.2f} (goal <= 1); beyond the learnt rollout "
            f"({rollout_s * 1e3:.3f} ms): states {(states_s - rollout_s) * 1e6:.0f} us, "
            f"actions {(actions_s - rollout_s) * 1e6:.0f} us"
        )


if __name__ == "__main__":
    main()
