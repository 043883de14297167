"""The arm's serial E_RMSE kernel as it was before the fused multiply-add kernel (teachlab
commit b0b629c, app/teaching/robots/arm.py), kept here only so that bench/study.py can time
a submission with the old kernel and the new one in one run (A/B on the shared machine).

The same arguments as app.teaching.robots.arm._rollout_rmse_kernel: Theta row by row, the
joint start state, the step and the target's task-space states.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from app.teaching.pendulum import DIVERGENCE_BOUND
from app.teaching.robots.arm import L1, L2, M1, M2, Theta

# sin and cos for the kernels at once: one Cody-Waite reduction x = n pi/2 + r, |r| <= pi/4
# (pi/2 split as in fdlibm, as the pendulum's _sin does), the Taylor series of sin r to r^17
# and of cos r to r^16 (truncation (pi/4)^18 / 18! < 1e-17), then the quadrant n mod 4
# picks and signs them, branch-free. About 30% faster per rollout than two calls of the
# pendulum's _sin for each of q1 and q2.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624879595063154e-21
_SIN_TERMS = tuple((-1) ** i / math.factorial(2 * i + 1) for i in range(8, -1, -1))
_COS_TERMS = tuple((-1) ** i / math.factorial(2 * i) for i in range(8, -1, -1))


@numba.njit(cache=True, inline="always")
def _sincos(x: float) -> tuple[float, float]:
    n = np.rint(x * (2.0 / math.pi))
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    r2 = r * r
    # Horner from the highest coefficient (not from 0 * r2 + it: the same value, one
    # dependent multiply-add fewer on the step's critical path).
    sin_poly = _SIN_TERMS[0]
    for coefficient in _SIN_TERMS[1:]:
        sin_poly = sin_poly * r2 + coefficient
    cos_poly = _COS_TERMS[0]
    for coefficient in _COS_TERMS[1:]:
        cos_poly = cos_poly * r2 + coefficient
    sin_r = r * sin_poly
    quarter = 0.25 * n
    quadrant = 4.0 * (quarter - math.floor(quarter))
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sin_x = (cos_poly if odd else sin_r) * (1.0 if quadrant < 1.5 else -1.0)
    cos_x = (sin_r if odd else cos_poly) * (1.0 if (quadrant < 0.5) | (quadrant > 2.5) else -1.0)
    return sin_x, cos_x


Kinematics = tuple[float, float, float, float, float, float, float, float, float, float]
"""What depends on the joint angles only: (px, py, J11, J12, J21, J22, M11, M12, M22, det M)."""


def _kinematics_of(q1: float, q2: float) -> Kinematics:
    # The end-effector's position, the Jacobian and the inertia matrix at the angles q.
    s1, c1 = _sincos(q1)
    s2, c2 = _sincos(q2)
    s12 = s1 * c2 + c1 * s2
    c12 = c1 * c2 - s1 * s2
    j11 = -L1 * s1 - L2 * s12
    j12 = -L2 * s12
    j21 = L1 * c1 + L2 * c12
    j22 = L2 * c12
    px = L1 * c1 + L2 * c12
    py = L1 * s1 + L2 * s12
    m11 = M1 * L1 * L1 + M2 * (L1 * L1 + 2.0 * L1 * L2 * c2 + L2 * L2)
    m12 = M2 * (L1 * L2 * c2 + L2 * L2)
    m22 = M2 * L2 * L2
    det = m11 * m22 - m12 * m12
    return px, py, j11, j12, j21, j22, m11, m12, m22, det


def _dynamics_of(
    k: Kinematics, w1: float, w2: float, t: Theta
) -> tuple[float, float, float, float]:
    # The end-effector's velocity pd = J qd and the joint accelerations qdd = M^-1 J^T F
    # with F = Theta phi(x); t is Theta row by row.
    px, py, j11, j12, j21, j22, m11, m12, m22, det = k
    vx = j11 * w1 + j12 * w2
    vy = j21 * w1 + j22 * w2
    fx = t[0] * px + t[1] * py + t[2] * vx + t[3] * vy + t[4]
    fy = t[5] * px + t[6] * py + t[7] * vx + t[8] * vy + t[9]
    tau1 = j11 * fx + j21 * fy
    tau2 = j12 * fx + j22 * fy
    a1 = (m22 * tau1 - m12 * tau2) / det
    a2 = (m11 * tau2 - m12 * tau1) / det
    return vx, vy, a1, a2


_kinematics = numba.njit(cache=True, nogil=True)(_kinematics_of)
_dynamics = numba.njit(cache=True, nogil=True)(_dynamics_of)
_kinematics_inlined = numba.njit(nogil=True, inline="always")(_kinematics_of)
_dynamics_inlined = numba.njit(nogil=True, inline="always")(_dynamics_of)


def _evaluate_state(
    q1: float, q2: float, w1: float, w2: float, t: Theta
) -> tuple[float, float, float, float, float, float]:
    # The task-space state (px, py, pxd, pyd) of the joint state (q, qd) and its joint
    # accelerations (qdd1, qdd2).
    k = _kinematics_inlined(q1, q2)
    vx, vy, a1, a2 = _dynamics_inlined(k, w1, w2, t)
    return k[0], k[1], vx, vy, a1, a2


_evaluate = numba.njit(cache=True, nogil=True)(_evaluate_state)
"""The compiled evaluation that the serial kernels call."""


@numba.njit(cache=True, nogil=True)
def _inside(values: tuple[float, float, float, float, float, float, float, float]) -> bool:
    ok = True
    for value in values:
        ok = ok & (abs(value) <= DIVERGENCE_BOUND)
    return ok


Step = tuple[float, float, float, float, float, float, float, float, float, float, bool]
"""The joint state (q1, q2, qd1, qd2) after a step, its task-space state (px, py, pxd, pyd),
its accelerations (qdd1, qdd2) and whether all of it is inside the divergence bound."""


@numba.njit(cache=True, nogil=True)
def _step(
    q1: float, q2: float, w1: float, w2: float, a1: float, a2: float, dt: float, t: Theta
) -> Step:
    # One classic RK4 step of (q, qd)' = (qd, qdd) from a state whose accelerations (a1, a2)
    # (stage k1) the caller already has, the evaluation at the new state (the next step's
    # k1) and the divergence test; the test's numpy reference spells out the same. Stage
    # i's input is (q + c_i v_i, qd + c_i k_(i-1)) with v_2 = qd, v_3 = qd + h k1 = the
    # velocity input of stage 2, v_4 = that of stage 3. The angles of stages 2 and 3 are
    # known when the step starts, so their sines and cosines (most of the work) come
    # first, independent of each other: the processor overlaps them, and one step's
    # critical path holds two evaluations instead of four (the same values as evaluating
    # the stages one after the other, bit for bit).
    h = 0.5 * dt
    v1 = w1 + h * a1
    v2 = w2 + h * a2
    k2 = _kinematics(q1 + h * w1, q2 + h * w2)
    k3 = _kinematics(q1 + h * v1, q2 + h * v2)
    _, _, b1, b2 = _dynamics(k2, v1, v2, t)
    u1 = w1 + h * b1
    u2 = w2 + h * b2
    k4 = _kinematics(q1 + dt * u1, q2 + dt * u2)
    _, _, c1, c2 = _dynamics(k3, u1, u2, t)
    z1 = w1 + dt * c1
    z2 = w2 + dt * c2
    _, _, d1, d2 = _dynamics(k4, z1, z2, t)
    sixth = dt / 6.0
    n1 = q1 + sixth * (w1 + 2.0 * v1 + 2.0 * u1 + z1)
    n2 = q2 + sixth * (w2 + 2.0 * v2 + 2.0 * u2 + z2)
    m1 = w1 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
    m2 = w2 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    kn = _kinematics(n1, n2)
    vx, vy, na1, na2 = _dynamics(kn, m1, m2, t)
    px, py = kn[0], kn[1]
    inside = _inside((n1, n2, m1, m2, px, py, vx, vy))
    return n1, n2, m1, m2, px, py, vx, vy, na1, na2, inside


@numba.njit(cache=True, nogil=True)
def _rollout_rmse_kernel(
    t: Theta,
    start: tuple[float, float, float, float],
    dt: float,
    target: NDArray[np.float64],
) -> tuple[float, bool]:
    n = target.shape[0] - 1
    q1, q2, w1, w2 = start
    px, py, vx, vy, a1, a2 = _evaluate(q1, q2, w1, w2, t)
    acc = 0.0
    diverged = False
    for i in range(1, n + 1):
        n1, n2, m1, m2, npx, npy, nvx, nvy, na1, na2, inside = _step(q1, q2, w1, w2, a1, a2, dt, t)
        if inside:
            q1, q2, w1, w2 = n1, n2, m1, m2
            px, py, vx, vy, a1, a2 = npx, npy, nvx, nvy, na1, na2
        else:
            diverged = True
        ex = px - target[i, 0]
        ey = py - target[i, 1]
        evx = vx - target[i, 2]
        evy = vy - target[i, 3]
        acc += math.sqrt(ex * ex + ey * ey + evx * evx + evy * evy)
    return acc / n, diverged


KERNEL = _rollout_rmse_kernel
"""What bench/study.py swaps in for app.teaching.robots.arm._rollout_rmse_kernel."""
