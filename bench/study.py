"""Benchmark of the rollout kernels and the whole simulation study (issue 2).

Prints, each pair measured in the same run:
1. one 3 s rollout of the core against a plain-Python RK4 loop of the same maths (goal >= 10x);
2. a batch of 5,400 rollouts (E_RMSE against the target) against a straightforward
   vectorised-numpy RK4 of the same maths (goal >= 1.5x);
3. the whole default study (54,000 learnt rollouts): wall seconds and peak memory
   (goal < 45 s and < 1 GB on the 2-core machine);
4. the sanity numbers of the closing note: mean E_l2 and median E_RMSE at w = pi/36 and
   pi/2 for S1 with sigma = 0.1, and whether each curve falls as w rises;
5. the two-link arm (issue 10): one 10 s rollout of the compiled kernel against a
   plain-numpy RK4 of the same equations (goal >= 20x), the server CPU of one arm
   submission (goal <= 5 ms), also with the serial kernel before the fused multiply-add one
   (bench/arm_kernel_before.py) in the same run, beside the pendulum's (which must not
   grow), the study's batch
   kernel against the serial one (CPU per rollout, the same numbers), and the arm's study
   of 10,000 random sets x 2 skills x 3 sigmas in wall and CPU seconds and peak memory
   (goal < 60 s and < 1 GB on 2 cores) with Spearman's rho of the index against E_RMSE
   per skill and sigma.

Run: .venv/bin/python bench/study.py [--trials 500] [--arm-sets 10000] [--only pendulum|arm]
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import time
from collections.abc import Callable
from typing import TypeVar
from unittest import mock

import arm_kernel_before
import numpy as np
from scipy.stats import spearmanr

from app.teaching import (
    A1,
    A2,
    DIVERGENCE_BOUND,
    S1,
    Skill,
    batch_rmse,
    evaluate_demonstration,
    get_robot,
    machine_teacher_optimum,
    simulate_rollout,
    target_rollout,
)
from app.teaching.index_study import IndexStudyConfig, run_index_study
from app.teaching.robots import arm as arm_module
from app.teaching.robots import inverse_kinematics
from app.teaching.study import StudyConfig, StudyResult, run_study

DT = 1e-4
STEPS = 30000

T = TypeVar("T")


def python_rk4_final_state(k: float, d: float, q: float, v: float) -> tuple[float, float]:
    """The core's maths as a plain-Python loop: RK4 of qdd = -(k sin q + d qd), held
    when it leaves the divergence bound."""
    for _ in range(STEPS):
        k1q, k1v = v, -(k * math.sin(q) + d * v)
        q2, v2 = q + 0.5 * DT * k1q, v + 0.5 * DT * k1v
        k2q, k2v = v2, -(k * math.sin(q2) + d * v2)
        q3, v3 = q + 0.5 * DT * k2q, v + 0.5 * DT * k2v
        k3q, k3v = v3, -(k * math.sin(q3) + d * v3)
        q4, v4 = q + DT * k3q, v + DT * k3v
        k4q, k4v = v4, -(k * math.sin(q4) + d * v4)
        qn = q + DT / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        vn = v + DT / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if abs(qn) > DIVERGENCE_BOUND or abs(vn) > DIVERGENCE_BOUND:
            break
        q, v = qn, vn
    return q, v


def numpy_batch_rmse(thetas: np.ndarray, target_states: np.ndarray) -> np.ndarray:
    """The same batch E_RMSE as a straightforward vectorised-numpy RK4 over all rollouts."""
    k, d = thetas[:, 0], thetas[:, 1]
    q = np.full(k.size, target_states[0, 0])
    v = np.full(k.size, target_states[0, 1])
    acc = np.zeros(k.size)

    def accel(q_: np.ndarray, v_: np.ndarray) -> np.ndarray:
        return -(k * np.sin(q_) + d * v_)

    for i in range(1, STEPS + 1):
        k1q, k1v = v, accel(q, v)
        k2q = v + 0.5 * DT * k1v
        k2v = accel(q + 0.5 * DT * k1q, k2q)
        k3q = v + 0.5 * DT * k2v
        k3v = accel(q + 0.5 * DT * k2q, k3q)
        k4q = v + DT * k3v
        k4v = accel(q + DT * k3q, k4q)
        qn = q + DT / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        vn = v + DT / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        inside = (np.abs(qn) <= DIVERGENCE_BOUND) & (np.abs(vn) <= DIVERGENCE_BOUND)
        q = np.where(inside, qn, q)
        v = np.where(inside, vn, v)
        acc += np.hypot(q - target_states[i, 0], v - target_states[i, 1])
    return acc / STEPS


def best_of(repeats: int, run: Callable[[], T]) -> tuple[float, T]:
    """The fastest of ``repeats`` runs in wall seconds, and the last run's value."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        value = run()
        times.append(time.perf_counter() - start)
    return min(times), value


def bench_single_rollout() -> None:
    theta = (9.5, 0.3)
    simulate_rollout(theta)  # compile or load the cached kernel
    core_s, rollout = best_of(5, lambda: simulate_rollout(theta))
    python_s, final = best_of(1, lambda: python_rk4_final_state(*theta, math.pi / 2, 0.0))
    agreement = np.max(np.abs(rollout.states[-1] - final) / np.abs(final))
    print(
        f"one 3 s rollout: core {core_s * 1e3:.2f} ms, plain Python {python_s:.2f} s, "
        f"ratio {python_s / core_s:.0f}x (goal >= 10x); final state rel. diff {agreement:.1e}"
    )


def bench_batch() -> None:
    target = target_rollout(S1)
    rng = np.random.default_rng(0)
    thetas = np.column_stack((9.81 + rng.normal(0, 0.5, 5400), rng.normal(0, 0.5, 5400)))
    batch_rmse(thetas[:2], target)
    core_s, (core_rmse, _) = best_of(3, lambda: batch_rmse(thetas, target))
    numpy_s, numpy_rmse = best_of(1, lambda: numpy_batch_rmse(thetas, target.states))
    agreement = np.max(np.abs(core_rmse - numpy_rmse) / numpy_rmse)
    print(
        f"5,400 rollouts: core {core_s:.2f} s, vectorised numpy {numpy_s:.2f} s, "
        f"ratio {numpy_s / core_s:.1f}x (goal >= 1.5x); E_RMSE rel. diff {agreement:.1e}"
    )


def report_sanity(result: StudyResult) -> None:
    by_key = {(c.skill, c.sigma, c.k): c for c in result.cells}
    for k in (1, 18):
        cell = by_key[("S1", 0.1, k)]
        print(
            f"S1, sigma = 0.1, w = {k}pi/36: mean E_l2 = {np.mean(cell.e_l2):.4f}, "
            f"median E_RMSE = {np.median(cell.e_rmse):.4f}"
        )
    for skill in result.config.skills:
        for sigma in result.config.sigmas:
            cells = [by_key[(skill.name, sigma, k)] for k in range(1, 19)]
            w = [c.w for c in cells]
            rmse = [float(np.mean(c.e_rmse)) for c in cells]
            l2 = [float(np.mean(c.e_l2)) for c in cells]
            rho_rmse = spearmanr(w, rmse).statistic
            rho_l2 = spearmanr(w, l2).statistic
            falls = rmse[-1] < rmse[0] and l2[-1] < l2[0] and rho_rmse < 0 and rho_l2 < 0
            diverged = sum(int(c.diverged.sum()) for c in cells)
            print(
                f"{skill.name}, sigma = {sigma}: mean E_RMSE {rmse[0]:.3g} -> {rmse[-1]:.3g}, "
                f"mean E_l2 {l2[0]:.3g} -> {l2[-1]:.3g} from pi/36 to pi/2; Spearman rho "
                f"{rho_rmse:.2f} / {rho_l2:.2f}; falls as w rises: {'yes' if falls else 'no'}; "
                f"diverged {diverged}"
            )


def numpy_arm_final_state(
    theta: np.ndarray, joints: np.ndarray, dt: float, steps: int
) -> np.ndarray:
    """The arm's closed loop M(q) qdd = J^T Theta (p, pd, 1) as a plain-numpy RK4 loop (one
    state vector, numpy's sin/cos and 2 x 2 solve), held when it leaves the bound."""

    def f(x: np.ndarray) -> np.ndarray:
        a, b = x[0], x[0] + x[1]
        sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
        p = np.array([ca + cb, sa + sb])
        J = np.array([[-sa - sb, -sb], [ca + cb, cb]])
        force = theta @ np.concatenate((p, J @ x[2:], [1.0]))
        c2 = np.cos(x[1])
        M = np.array([[3.0 + 2.0 * c2, 1.0 + c2], [1.0 + c2, 1.0]])
        return np.concatenate((x[2:], np.linalg.solve(M, J.T @ force)))

    x = np.array(joints, dtype=float)
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        nxt = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if np.any(np.abs(nxt) > DIVERGENCE_BOUND):
            break
        x = nxt
    return x


def bench_arm_rollout() -> None:
    arm = get_robot("arm")
    theta = A2.theta_star_matrix
    arm.simulate(theta)  # compile or load the cached kernel
    core_s, rollout = best_of(5, lambda: arm.simulate(theta))
    start = inverse_kinematics(A2.x0)
    numpy_s, final = best_of(1, lambda: numpy_arm_final_state(theta, start, arm.dt, 10_000))
    assert rollout.robot_states is not None
    agreement = np.max(np.abs(rollout.robot_states[-1] - final))
    print(
        f"arm, one 10 s rollout: core {core_s * 1e3:.2f} ms, plain numpy {numpy_s:.2f} s, "
        f"ratio {numpy_s / core_s:.0f}x (goal >= 20x); final joint state abs. diff {agreement:.1e}"
    )


def submission_cpu(skill: Skill, sets: list[np.ndarray], noise: list[np.ndarray]) -> float:
    """CPU seconds (time.process_time) of one evaluate_demonstration, the mean over the sets."""
    evaluate_demonstration(skill, sets[0], noise[0])  # compile or load, fill the caches
    start = time.process_time()
    for points, eps in zip(sets, noise, strict=True):
        evaluate_demonstration(skill, points, eps)
    return (time.process_time() - start) / len(sets)


def bench_submissions(count: int = 200, rounds: int = 4) -> None:
    """Server CPU of one submission of each robot as the server computes it (target rollout
    and optimum cached, as they are after the first request of a study), the arm's beside
    the same submissions with the serial kernel before the fused multiply-add one
    (bench/arm_kernel_before.py): the two alternate in rounds, so that the others' load on
    the shared machine falls on both alike."""
    arm = get_robot("arm")
    domain = arm.domain()
    machine_teacher_optimum("arm", domain, 5)
    rng = np.random.default_rng(1)
    arm_sets = [arm.sample_domain(rng, 5, domain) for _ in range(count)]
    arm_noise = [rng.normal(0.0, 0.1, size=(5, 2)) for _ in range(count)]
    pendulum_sets = [
        np.column_stack((rng.uniform(-math.pi, math.pi, 2), rng.uniform(-5.0, 5.0, 2)))
        for _ in range(count)
    ]
    pendulum_noise = [rng.normal(0.0, 0.1, size=2) for _ in range(count)]
    arm_s, before_s, pendulum_s = [], [], []
    for _ in range(rounds):
        arm_s.append(submission_cpu(A1, arm_sets, arm_noise))
        with mock.patch.object(arm_module, "_rollout_rmse_kernel", arm_kernel_before.KERNEL):
            before_s.append(submission_cpu(A1, arm_sets, arm_noise))
        pendulum_s.append(submission_cpu(S1, pendulum_sets, pendulum_noise))

    def e_rmse() -> np.ndarray:
        pairs = zip(arm_sets, arm_noise, strict=True)
        return np.array([evaluate_demonstration(A1, p, e).e_rmse for p, e in pairs])

    after = e_rmse()
    with mock.patch.object(arm_module, "_rollout_rmse_kernel", arm_kernel_before.KERNEL):
        before = e_rmse()
    change = np.max(np.abs(after - before) / before)
    print(
        f"one submission (evaluate_demonstration, mean of {count}, median of {rounds} rounds): "
        f"arm {np.median(arm_s) * 1e3:.2f} ms CPU (goal <= 5 ms; with the kernel before "
        f"{np.median(before_s) * 1e3:.2f} ms, E_RMSE rel. change at most {change:.1e}), "
        f"pendulum {np.median(pendulum_s) * 1e3:.2f} ms CPU"
    )


def bench_arm_batch(count: int = 256) -> None:
    """The study's batch kernel (blocks of controllers in SIMD lanes, one thread per core)
    against the serial E_RMSE kernel on the same controllers, CPU per rollout."""
    arm = get_robot("arm")
    target = target_rollout(A2)
    rng = np.random.default_rng(2)
    thetas = A2.theta_star_matrix + rng.normal(0.0, 0.1, size=(count, 2, 5))
    arm.batch_rmse(thetas[:2], target)
    arm.rollout_rmse(thetas[0], target)
    start, cpu_start = time.perf_counter(), time.process_time()
    batch, _ = arm.batch_rmse(thetas, target)
    batch_wall, batch_cpu = time.perf_counter() - start, time.process_time() - cpu_start
    cpu_start = time.process_time()
    serial = [arm.rollout_rmse(theta, target)[0] for theta in thetas]
    serial_cpu = time.process_time() - cpu_start
    same = bool(np.array_equal(batch, serial))
    print(
        f"arm, {count} rollouts: batch {batch_cpu / count * 1e3:.2f} ms CPU per rollout "
        f"({batch_wall:.2f} s wall), serial {serial_cpu / count * 1e3:.2f} ms CPU per rollout, "
        f"ratio {serial_cpu / batch_cpu:.1f}x; the same E_RMSE bit for bit: "
        f"{'yes' if same else 'NO'}"
    )


def bench_arm_study(n_sets: int) -> None:
    config = IndexStudyConfig(skills=(A1, A2), n_sets=n_sets)
    # The optimum's search is once per study; time it apart from the rollouts (anew: the
    # submissions' part above has cached it).
    machine_teacher_optimum.cache_clear()
    start = time.perf_counter()
    machine_teacher_optimum("arm", config.study_domain, config.n_points)
    search_s = time.perf_counter() - start
    # Compile (or load) the batch kernel before the clock starts.
    run_index_study(IndexStudyConfig(skills=(A1,), sigmas=(0.1,), n_sets=2, optimum_draws=1))
    load_before = os.getloadavg()[0]
    start, cpu_start = time.perf_counter(), time.process_time()
    result = run_index_study(config)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    cores = os.cpu_count() or 1
    print(
        f"arm study ({n_sets:,} sets x 2 skills x 3 sigmas, {config.n_rollouts:,} learnt "
        f"rollouts): {wall:.1f} s wall (goal < 60 s), peak memory of the process "
        f"{peak_mb:.0f} MB (goal < 1 GB); optimum search {search_s:.1f} s (once per study)"
    )
    print(
        f"  CPU {cpu:.1f} s over {cores} cores (= {cpu / cores:.1f} s wall if idle); "
        f"load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after"
    )
    for cell in result.cells:
        print(
            f"  {cell.skill}, sigma = {cell.sigma}: Spearman rho (index, E_RMSE) = "
            f"{cell.spearman_rho:.3f}, median E_RMSE {np.median(cell.e_rmse):.4f}, machine "
            f"teacher's {np.median(cell.optimum_e_rmse):.4f}, diverged {int(cell.diverged.sum())}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=500)
    parser.add_argument("--arm-sets", type=int, default=10_000)
    parser.add_argument("--only", choices=["pendulum", "arm"], default=None)
    args = parser.parse_args()
    if args.only != "pendulum":
        bench_arm_rollout()
        bench_submissions()
        bench_arm_batch()
        bench_arm_study(args.arm_sets)
    if args.only == "arm":
        return
    bench_single_rollout()
    bench_batch()
    config = StudyConfig(trials=args.trials)
    load_before = os.getloadavg()[0]
    start, cpu_start = time.perf_counter(), time.process_time()
    result = run_study(config)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"whole study ({config.n_rollouts:,} learnt rollouts): {wall:.1f} s wall "
        f"(goal < 45 s), peak memory of the process {peak_mb:.0f} MB (goal < 1 GB)"
    )
    # Other jobs on the shared machine stretch wall time; the CPU seconds spread over the
    # cores are what the study costs on an idle machine.
    cores = os.cpu_count() or 1
    print(
        f"  CPU {cpu:.1f} s over {cores} cores (= {cpu / cores:.1f} s wall if idle); "
        f"load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after"
    )
    report_sanity(result)


if __name__ == "__main__":
    main()
