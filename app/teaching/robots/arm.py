"""The planar two-link arm of SPEC section 6 as a :class:`~app.teaching.robots.base.Robot`.

Links l1 = l2 = 1 m with point masses m1 = m2 = 1 kg at their ends, joint angles
q = (q1, q2). A via point is the end-effector's task-space state x = (px, py, pxd, pyd),
the features are phi(x) = (px, py, pxd, pyd, 1) and the skill model is a force
F = Theta phi(x) at the end-effector, Theta of shape 2 x 5. The robot compensates gravity
and Coriolis, so the closed loop is M(q) qdd = J(q)^T F, integrated with classic RK4 in
joint space:

    p  = (l1 c1 + l2 c12, l1 s1 + l2 s12),  pd = J(q) qd,
    J  = [[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]],
    M11 = m1 l1^2 + m2 (l1^2 + 2 l1 l2 c2 + l2^2), M12 = m2 (l1 l2 c2 + l2^2), M22 = m2 l2^2,

where c1 = cos q1, s12 = sin(q1 + q2) and so on. det M = m1 m2 l1^2 l2^2 + m2^2 l1^2 l2^2
sin^2 q2 > 0, so the joint-space loop has no singularity even where J has one.

Divergence rule (SPEC section 1 on this robot): a step that takes any of |q1|, |q2|,
|qd1|, |qd2| or the task-space state beyond 1e6 is not taken; the rollout is marked
diverged and held at its last state inside the bound to the end.

The serial kernels share one RK4 step (:func:`_step`, inlined into each) around one compiled
evaluation of the dynamics (:func:`_evaluate`, called four times a step): one kernel records
every state (for the server and the pages), the other accumulates E_RMSE against the cached
target as it integrates (one submission). The batch E_RMSE kernel (the study) integrates
blocks of controllers side by side, every quantity a row across the block, so its loops run
in SIMD lanes (4 controllers per instruction, about 4x the serial kernel's throughput); it
runs without the GIL on one chunk of controllers per core in threads. All of them do the
same arithmetic in the same order with the same fast-math flag (:data:`_FASTMATH`, fused
multiply-adds), so the batch gives the serial kernel's numbers bit for bit. Only _sincos
(into the evaluation), the step (into the serial kernels) and the evaluation (once, into the
batch kernel's loop over a block) are inlined at numba's IR level: each IR-inlined copy is
typed and optimised again, and inlining the evaluation four times into a kernel took half a
minute to compile on a cold cache.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.teaching.pendulum import DIVERGENCE_BOUND, Rollout, _n_steps
from app.teaching.robots.base import _EDGE_SLACK, Coordinate, Domain, Robot

L1 = 1.0
L2 = 1.0
M1 = 1.0
M2 = 1.0
"""Link lengths [m] and point masses [kg] (SPEC section 6)."""

REACH = L1 + L2
"""The largest |p| the end-effector reaches."""

DEFAULT_V_MAX = 1.5
"""The domain's bound on pxd and pyd in m/s (SPEC section 6)."""

START_POSITION = (0.2, 0.3)
"""The end-effector's position at rest at t = 0 (SPEC section 6)."""

_THREADS = os.cpu_count() or 1
"""Threads batch_rmse runs its chunks of controllers on: one per core."""

_FASTMATH = {"contract"}
"""The kernels' only fast-math flag: a multiply and the add that uses it may become one fused
multiply-add (one rounding instead of two: the numbers change by rounding only). It halves
the dependent operations of the sine and cosine polynomials and of RK4's updates, about half
of a rollout's time. No "nnan" or "ninf" (the divergence test must see NaN and inf) and no
"reassoc": reassociation would undo the Cody-Waite reduction below, and the batch kernel's
SIMD loops must give the serial kernel's numbers bit for bit."""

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


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH)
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
    # n mod 4 in floating point (np.floor, not math.floor, whose integer result costs two
    # conversions on the critical path).
    quarter = 0.25 * n
    quadrant = 4.0 * (quarter - np.floor(quarter))
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sin_x = (cos_poly if odd else sin_r) * (1.0 if quadrant < 1.5 else -1.0)
    cos_x = (sin_r if odd else cos_poly) * (1.0 if (quadrant < 0.5) | (quadrant > 2.5) else -1.0)
    return sin_x, cos_x


Theta = tuple[float, float, float, float, float, float, float, float, float, float]


def _evaluate_state(
    q1: float, q2: float, w1: float, w2: float, t: Theta
) -> tuple[float, float, float, float, float, float]:
    # The task-space state (px, py, pxd, pyd) of the joint state (q, qd) and its joint
    # accelerations qdd = M^-1 J^T F with F = Theta phi(x); t is Theta row by row. One
    # division: det M is scaled by its reciprocal, not divided by twice.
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
    inverse_det = 1.0 / (m11 * m22 - m12 * m12)
    vx = j11 * w1 + j12 * w2
    vy = j21 * w1 + j22 * w2
    fx = t[0] * px + t[1] * py + t[2] * vx + t[3] * vy + t[4]
    fy = t[5] * px + t[6] * py + t[7] * vx + t[8] * vy + t[9]
    tau1 = j11 * fx + j21 * fy
    tau2 = j12 * fx + j22 * fy
    a1 = (m22 * tau1 - m12 * tau2) * inverse_det
    a2 = (m11 * tau2 - m12 * tau1) * inverse_det
    return px, py, vx, vy, a1, a2


_evaluate = numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")(
    _evaluate_state
)
"""The compiled evaluation that the serial kernels call: compiled once and called four times
a step (inlining it four times into each kernel took numba half a minute to compile, for
little: the call is a small part of an evaluation)."""
_evaluate_inlined = numba.njit(nogil=True, inline="always")(_evaluate_state)
"""The same evaluation inlined into the batch kernel's loop over a block, so it runs in SIMD
lanes (one inlined copy: numba types and optimises each copy again). An inlined copy is
compiled with the flags of the function it lands in, so _block_stage has _FASTMATH too."""


Step = tuple[float, float, float, float, float, float, float, float, float, float, bool]
"""The joint state (q1, q2, qd1, qd2) after a step, its task-space state (px, py, pxd, pyd),
its accelerations (qdd1, qdd2) and whether all of it is inside the divergence bound."""


@numba.njit(cache=True, inline="always", fastmath=_FASTMATH, error_model="numpy")
def _step(
    q1: float, q2: float, w1: float, w2: float, a1: float, a2: float, dt: float, t: Theta
) -> Step:
    # One classic RK4 step of (q, qd)' = (qd, qdd) from a state whose accelerations (a1, a2)
    # (stage k1) the caller already has, the evaluation at the new state (the next step's
    # k1) and the divergence test; the test's numpy reference spells out the same. Stage
    # i's input is (q + c_i v_i, qd + c_i k_(i-1)) with v_2 = qd, v_3 = qd + h k1 = the
    # velocity input of stage 2, v_4 = that of stage 3. Inlined into both serial kernels
    # (it is a few dozen operations around four calls), so no tuple of eleven values is
    # passed back through memory every step.
    h = 0.5 * dt
    v1 = w1 + h * a1
    v2 = w2 + h * a2
    _, _, _, _, b1, b2 = _evaluate(q1 + h * w1, q2 + h * w2, v1, v2, t)
    u1 = w1 + h * b1
    u2 = w2 + h * b2
    _, _, _, _, c1, c2 = _evaluate(q1 + h * v1, q2 + h * v2, u1, u2, t)
    z1 = w1 + dt * c1
    z2 = w2 + dt * c2
    _, _, _, _, d1, d2 = _evaluate(q1 + dt * u1, q2 + dt * u2, z1, z2, t)
    sixth = dt / 6.0
    n1 = q1 + sixth * (w1 + 2.0 * v1 + 2.0 * u1 + z1)
    n2 = q2 + sixth * (w2 + 2.0 * v2 + 2.0 * u2 + z2)
    m1 = w1 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
    m2 = w2 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    px, py, vx, vy, na1, na2 = _evaluate(n1, n2, m1, m2, t)
    inside = True
    for value in (n1, n2, m1, m2, px, py, vx, vy):
        inside = inside & (abs(value) <= DIVERGENCE_BOUND)
    return n1, n2, m1, m2, px, py, vx, vy, na1, na2, inside


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")
def _rollout_kernel(
    t: Theta,
    start: tuple[float, float, float, float],
    dt: float,
    joints: NDArray[np.float64],
    task: NDArray[np.float64],
) -> bool:
    q1, q2, w1, w2 = start
    px, py, vx, vy, a1, a2 = _evaluate(q1, q2, w1, w2, t)
    joints[0, 0], joints[0, 1], joints[0, 2], joints[0, 3] = q1, q2, w1, w2
    task[0, 0], task[0, 1], task[0, 2], task[0, 3] = px, py, vx, vy
    for i in range(1, joints.shape[0]):
        n1, n2, m1, m2, npx, npy, nvx, nvy, na1, na2, inside = _step(q1, q2, w1, w2, a1, a2, dt, t)
        if not inside:
            # From the held state the same step leaves the bound again: hold it to the end.
            joints[i:, 0], joints[i:, 1], joints[i:, 2], joints[i:, 3] = q1, q2, w1, w2
            task[i:, 0], task[i:, 1], task[i:, 2], task[i:, 3] = px, py, vx, vy
            return True
        q1, q2, w1, w2 = n1, n2, m1, m2
        px, py, vx, vy, a1, a2 = npx, npy, nvx, nvy, na1, na2
        joints[i, 0], joints[i, 1], joints[i, 2], joints[i, 3] = q1, q2, w1, w2
        task[i, 0], task[i, 1], task[i, 2], task[i, 3] = px, py, vx, vy
    return False


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")
def _rollout_rmse_kernel(
    t: Theta,
    start: tuple[float, float, float, float],
    dt: float,
    target: NDArray[np.float64],
) -> tuple[float, bool]:
    # E_RMSE accumulated as it integrates, against the cached target's task-space states.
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


_LANES = 32
"""Controllers a block of the batch kernel integrates side by side."""

# The batch kernel's scratch: one row of _LANES values per quantity of the block's controllers
# (structure of arrays), at constant offsets in one flat array, so that the compiler sees
# that the loops over the block neither overlap nor depend on each other and runs them in
# SIMD lanes. The rows, in units of _LANES:
_THETA = 0  # 10 rows: Theta row by row
_STATE = 10  # q1, q2, qd1, qd2, qdd1, qdd2, px, py, pxd, pyd of the last step inside the bound
_DIRECTION = 20  # a stage's (dq1, dq2, dqd1, dqd2): its input is state + coef * direction
_STAGE = 24  # a stage's output: its input (q1, q2, qd1, qd2), task-space state, (qdd1, qdd2)
_SAVED = 34  # (v, b), (u, c), (z, d) of stages 2, 3 and 4, 4 rows each (see _step)
_SUM = 46  # the sum of the task-space errors so far
_DIVERGED = 47  # 1.0 once the controller has diverged
_ROWS = 48


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")
def _block_stage(s: NDArray[np.float64], coef: float) -> None:
    # One RK4 stage (or the evaluation at the new state) for every controller of the block.
    for k in range(_LANES):
        q1 = s[(_STATE + 0) * _LANES + k] + coef * s[(_DIRECTION + 0) * _LANES + k]
        q2 = s[(_STATE + 1) * _LANES + k] + coef * s[(_DIRECTION + 1) * _LANES + k]
        w1 = s[(_STATE + 2) * _LANES + k] + coef * s[(_DIRECTION + 2) * _LANES + k]
        w2 = s[(_STATE + 3) * _LANES + k] + coef * s[(_DIRECTION + 3) * _LANES + k]
        t = (
            s[(_THETA + 0) * _LANES + k],
            s[(_THETA + 1) * _LANES + k],
            s[(_THETA + 2) * _LANES + k],
            s[(_THETA + 3) * _LANES + k],
            s[(_THETA + 4) * _LANES + k],
            s[(_THETA + 5) * _LANES + k],
            s[(_THETA + 6) * _LANES + k],
            s[(_THETA + 7) * _LANES + k],
            s[(_THETA + 8) * _LANES + k],
            s[(_THETA + 9) * _LANES + k],
        )
        px, py, vx, vy, a1, a2 = _evaluate_inlined(q1, q2, w1, w2, t)
        s[(_STAGE + 0) * _LANES + k] = q1
        s[(_STAGE + 1) * _LANES + k] = q2
        s[(_STAGE + 2) * _LANES + k] = w1
        s[(_STAGE + 3) * _LANES + k] = w2
        s[(_STAGE + 4) * _LANES + k] = px
        s[(_STAGE + 5) * _LANES + k] = py
        s[(_STAGE + 6) * _LANES + k] = vx
        s[(_STAGE + 7) * _LANES + k] = vy
        s[(_STAGE + 8) * _LANES + k] = a1
        s[(_STAGE + 9) * _LANES + k] = a2


@numba.njit(cache=True, nogil=True)
def _copy_rows(s: NDArray[np.float64], source: int, destination: int, rows: int) -> None:
    for k in range(rows * _LANES):
        s[destination * _LANES + k] = s[source * _LANES + k]


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, error_model="numpy")
def _block_rmse(
    s: NDArray[np.float64],
    start: tuple[float, float, float, float],
    dt: float,
    target: NDArray[np.float64],
) -> None:
    # E_RMSE of the block's controllers (Theta in the scratch's _THETA rows): the arithmetic
    # of _rollout_rmse_kernel, value for value, in another order of the loops. The four
    # evaluations of a step are one loop over the stages, so _evaluate is inlined once.
    n = target.shape[0] - 1
    h = 0.5 * dt
    sixth = dt / 6.0
    q1, q2, w1, w2 = start
    for k in range(_LANES):
        t = (
            s[(_THETA + 0) * _LANES + k],
            s[(_THETA + 1) * _LANES + k],
            s[(_THETA + 2) * _LANES + k],
            s[(_THETA + 3) * _LANES + k],
            s[(_THETA + 4) * _LANES + k],
            s[(_THETA + 5) * _LANES + k],
            s[(_THETA + 6) * _LANES + k],
            s[(_THETA + 7) * _LANES + k],
            s[(_THETA + 8) * _LANES + k],
            s[(_THETA + 9) * _LANES + k],
        )
        state = (q1, q2, w1, w2, *_evaluate(q1, q2, w1, w2, t))
        for r in range(10):
            s[(_STATE + r) * _LANES + k] = state[_STATE_FROM_START[r]]
        s[_SUM * _LANES + k] = 0.0
        s[_DIVERGED * _LANES + k] = 0.0
    for i in range(1, n + 1):
        for stage in range(4):
            if stage == 0:  # k2 from (q + h qd, qd + h k1)
                _copy_rows(s, _STATE + 2, _DIRECTION, 4)
                coef = h
            elif stage == 1:  # k3 from (q + h v, qd + h b), v = qd + h k1
                _copy_rows(s, _SAVED + 0, _DIRECTION, 4)
                coef = h
            elif stage == 2:  # k4 from (q + dt u, qd + dt c), u = qd + h b
                _copy_rows(s, _SAVED + 4, _DIRECTION, 4)
                coef = dt
            else:  # the new state, q + dt/6 (qd + 2 v + 2 u + z), and its evaluation
                for r in range(2):
                    for k in range(_LANES):
                        w = s[(_STATE + 2 + r) * _LANES + k]
                        a = s[(_STATE + 4 + r) * _LANES + k]
                        v = s[(_SAVED + 0 + r) * _LANES + k]
                        b = s[(_SAVED + 2 + r) * _LANES + k]
                        u = s[(_SAVED + 4 + r) * _LANES + k]
                        c = s[(_SAVED + 6 + r) * _LANES + k]
                        z = s[(_SAVED + 8 + r) * _LANES + k]
                        d = s[(_SAVED + 10 + r) * _LANES + k]
                        s[(_DIRECTION + r) * _LANES + k] = w + 2.0 * v + 2.0 * u + z
                        s[(_DIRECTION + 2 + r) * _LANES + k] = a + 2.0 * b + 2.0 * c + d
                coef = sixth
            _block_stage(s, coef)
            if stage < 3:
                # Keep the stage's input velocity (v, u or z) and its accelerations.
                _copy_rows(s, _STAGE + 2, _SAVED + 4 * stage, 2)
                _copy_rows(s, _STAGE + 8, _SAVED + 4 * stage + 2, 2)
        tx = target[i, 0]
        ty = target[i, 1]
        tvx = target[i, 2]
        tvy = target[i, 3]
        for k in range(_LANES):
            inside = True
            for r in range(8):
                inside = inside & (abs(s[(_STAGE + r) * _LANES + k]) <= DIVERGENCE_BOUND)
            # A step that leaves the bound is not taken: the state is held (see _step).
            for r in range(10):
                row = (_STATE + r) * _LANES + k
                s[row] = s[(_STAGE + _STATE_FROM_STAGE[r]) * _LANES + k] if inside else s[row]
            diverged_row = _DIVERGED * _LANES + k
            s[diverged_row] = s[diverged_row] if inside else 1.0
            ex = s[(_STATE + 6) * _LANES + k] - tx
            ey = s[(_STATE + 7) * _LANES + k] - ty
            evx = s[(_STATE + 8) * _LANES + k] - tvx
            evy = s[(_STATE + 9) * _LANES + k] - tvy
            s[_SUM * _LANES + k] += math.sqrt(ex * ex + ey * ey + evx * evx + evy * evy)


_STATE_FROM_STAGE = (0, 1, 2, 3, 8, 9, 4, 5, 6, 7)
"""Where each _STATE row is in a stage's output rows (the same order as an initial state
and its evaluation)."""
_STATE_FROM_START = _STATE_FROM_STAGE


@numba.njit(cache=True, nogil=True)
def _batch_rmse_kernel(
    thetas: NDArray[np.float64],
    start: tuple[float, float, float, float],
    dt: float,
    target: NDArray[np.float64],
    rmse: NDArray[np.float64],
    diverged: NDArray[np.bool_],
) -> None:
    # thetas is (M, 10), Theta row by row per controller, taken _LANES at a time (the last
    # block padded with copies of its last controller). Serial and without the GIL:
    # batch_rmse runs it on chunks in threads (a parallel=True kernel took a minute to
    # compile).
    n = target.shape[0] - 1
    s = np.empty(_ROWS * _LANES)
    m = thetas.shape[0]
    for lo in range(0, m, _LANES):
        for k in range(_LANES):
            row = thetas[min(lo + k, m - 1)]
            for j in range(10):
                s[(_THETA + j) * _LANES + k] = row[j]
        _block_rmse(s, start, dt, target)
        for k in range(min(_LANES, m - lo)):
            rmse[lo + k] = s[_SUM * _LANES + k] / n
            diverged[lo + k] = s[_DIVERGED * _LANES + k] != 0.0


def _as_tuple(theta: NDArray[np.float64]) -> Theta:
    a = [float(v) for v in theta.ravel()]
    return (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9])


def forward_kinematics(joint_states: ArrayLike) -> NDArray[np.float64]:
    """Task-space states (px, py, pxd, pyd) of joint states (q1, q2, qd1, qd2), rows to rows."""
    arr = np.asarray(joint_states, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"joint states must have shape (N, 4), got {arr.shape}")
    q1, q2, w1, w2 = arr.T
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
    px = L1 * c1 + L2 * c12
    py = L1 * s1 + L2 * s12
    vx = (-L1 * s1 - L2 * s12) * w1 - L2 * s12 * w2
    vy = (L1 * c1 + L2 * c12) * w1 + L2 * c12 * w2
    return np.column_stack((px, py, vx, vy))


def inverse_kinematics(task_state: ArrayLike) -> NDArray[np.float64]:
    """The joint state (q1, q2, qd1, qd2) of one task-space state, on the elbow branch
    q2 in [0, pi] (SPEC section 6).

    Raises
    ------
    ValueError
        If the position is out of reach, or a velocity is asked for where J is singular.
    """
    px, py, vx, vy = (float(v) for v in np.asarray(task_state, dtype=float).reshape(4))
    r2 = px * px + py * py
    c2 = (r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not -1.0 - 1e-12 <= c2 <= 1.0 + 1e-12:
        raise ValueError(f"the position ({px:.6g}, {py:.6g}) is out of the arm's reach")
    q2 = math.acos(min(1.0, max(-1.0, c2)))
    q1 = math.atan2(py, px) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q1 + q2), math.cos(q1 + q2)
    jacobian = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
    if vx == 0.0 and vy == 0.0:
        return np.array([q1, q2, 0.0, 0.0])
    if abs(np.linalg.det(jacobian)) < 1e-12:
        raise ValueError("a velocity cannot be set where the arm is stretched out or folded")
    w1, w2 = np.linalg.solve(jacobian, [vx, vy])
    return np.array([q1, q2, float(w1), float(w2)])


class TwoLinkArm(Robot):
    """The planar two-link arm of SPEC section 6 (force control at the end-effector)."""

    name = "arm"
    coordinates = (
        Coordinate("px", "m", "position x"),
        Coordinate("py", "m", "position y"),
        Coordinate("pxd", "m/s", "velocity x"),
        Coordinate("pyd", "m/s", "velocity y"),
    )
    n_outputs = 2
    n_features = 5
    action_names = ("fx", "fy")
    action_symbol = "F"
    action_unit = "N"
    action_bound_key = "F_max"
    default_x0 = (*START_POSITION, 0.0, 0.0)
    duration = 10.0
    dt = 1e-3
    joint_angles = ("q1", "q2")
    decade_measures = ("abs_det_phibar",)

    def domain(self, v_max: float | None = None) -> Domain:
        """px, py in [0, 2] with |p| <= 2; pxd, pyd in [-V, V], V = 1.5 m/s unless given."""
        v = DEFAULT_V_MAX if v_max is None else float(v_max)
        return Domain(
            names=self.coordinate_names,
            low=(0.0, 0.0, -v, -v),
            high=(REACH, REACH, v, v),
            max_reach=REACH,
        )

    @staticmethod
    def _reach(domain: Domain) -> float:
        return REACH if domain.max_reach is None else min(REACH, domain.max_reach)

    def violation(self, point: ArrayLike, domain: Domain) -> str | None:
        """The box's reason, or that |p| exceeds the reach (the domain's, at most l1 + l2)."""
        row = self.as_states(point, rows=1)[0]
        reason = domain.box_violation(row)
        if reason is not None:
            return reason
        reach = self._reach(domain)
        distance = float(np.hypot(row[0], row[1]))
        if distance > reach + _EDGE_SLACK:
            return f"|p| = {distance:.6g} m is beyond the reachable {reach:.6g} m"
        return None

    def domain_problem(self, domain: Domain) -> tuple[str, str] | None:
        """A position interval beyond the reach, or a box with no reachable position."""
        reach = self._reach(domain)
        for index, name in enumerate(("px", "py")):
            low, high = domain.low[index], domain.high[index]
            if low < -reach - _EDGE_SLACK or high > reach + _EDGE_SLACK:
                return name, (
                    f"[{low:g}, {high:g}] m reaches beyond the arm's reach: the end-effector "
                    f"is at most {reach:g} m from the shoulder, so {name} is in [-{reach:g}, "
                    f"{reach:g}]"
                )
        nearest = [min(max(0.0, domain.low[i]), domain.high[i]) for i in (0, 1)]
        if math.hypot(*nearest) >= reach:
            return "px", (
                f"no position of the box px in [{domain.low[0]:g}, {domain.high[0]:g}], py in "
                f"[{domain.low[1]:g}, {domain.high[1]:g}] is within the arm's reach of {reach:g} m"
            )
        return None

    def contains(self, points: ArrayLike, domain: Domain) -> NDArray[np.bool_]:
        """Whether each row lies in ``domain``: :meth:`violation`'s tests on all rows at once
        (the study draws its sets by rejection, a Python call per point took seconds)."""
        states = self.as_states(points)
        low = np.asarray(domain.low) - _EDGE_SLACK
        high = np.asarray(domain.high) + _EDGE_SLACK
        in_box = ((low <= states) & (states <= high)).all(axis=1)
        distance = np.hypot(states[:, 0], states[:, 1])
        inside: NDArray[np.bool_] = in_box & (distance <= self._reach(domain) + _EDGE_SLACK)
        return inside

    def validate_points(self, points: ArrayLike, domain: Domain) -> NDArray[np.float64]:
        """The base class's check and message, with the common case (all inside) tested on
        all rows at once: a submission validates its points several times."""
        states = self.as_states(points)
        if self.contains(states, domain).all():
            return states
        return super().validate_points(states, domain)

    def from_unit_cube(self, u: NDArray[np.float64], domain: Domain) -> NDArray[np.float64]:
        """Onto the box cut by the disc |p| <= reach: px runs over the part of its interval
        where some py is reachable, then py over what is reachable at that px."""
        lo, hi = np.asarray(domain.low), np.asarray(domain.high)
        reach = self._reach(domain)
        nearest_y = 0.0 if lo[1] <= 0.0 <= hi[1] else min(lo[1] ** 2, hi[1] ** 2)
        x_span = math.sqrt(max(reach**2 - nearest_y, 0.0))
        x_lo, x_hi = max(lo[0], -x_span), min(hi[0], x_span)
        px = x_lo + u[:, 0] * (x_hi - x_lo)
        y_span = np.sqrt(np.maximum(reach**2 - px**2, 0.0))
        y_lo, y_hi = np.maximum(lo[1], -y_span), np.minimum(hi[1], y_span)
        py = y_lo + u[:, 1] * np.maximum(y_hi - y_lo, 0.0)
        velocity = lo[2:] + u[:, 2:] * (hi[2:] - lo[2:])
        return np.column_stack((px, py, velocity))

    def features(self, X: ArrayLike) -> NDArray[np.float64]:
        """phi(x) = (px, py, pxd, pyd, 1)."""
        states = self.as_states(X)
        phi = np.empty((states.shape[0], 5))
        phi[:, :4] = states
        phi[:, 4] = 1.0
        return phi

    def normalised_features(self, X: ArrayLike, domain: Domain) -> NDArray[np.float64]:
        """phibar(x) = (px / R, py / R, pxd / Vx, pyd / Vy, 1) / sqrt(5): R the reach, V the
        velocity bounds (2 and 1.5 by default), so the norm is <= 1 on the domain."""
        states = self.as_states(X)
        scale = np.array(
            [
                self._reach(domain),
                self._reach(domain),
                max(abs(domain.low[2]), abs(domain.high[2])),
                max(abs(domain.low[3]), abs(domain.high[3])),
            ]
        )
        phibar = np.empty((states.shape[0], 5))
        np.divide(states, scale, out=phibar[:, :4])
        phibar[:, 4] = 1.0
        phibar /= math.sqrt(5.0)
        return phibar

    def simulate(
        self,
        theta: ArrayLike,
        x0: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
    ) -> Rollout:
        """The closed loop M(q) qdd = J^T Theta phi(x) from the task-space state ``x0``
        (joint state on the elbow branch q2 in [0, pi]); ``states`` are task-space states,
        ``robot_states`` the joint states (q1, q2, qd1, qd2)."""
        t = _as_tuple(self.as_theta(theta))
        step = self.dt if dt is None else float(dt)
        n = _n_steps(self.duration if duration is None else duration, step)
        start = self._start(self.default_x0 if x0 is None else x0)
        joints = np.empty((n + 1, 4))
        task = np.empty((n + 1, 4))
        diverged = _rollout_kernel(t, start, step, joints, task)
        times = np.asarray(np.arange(n + 1) * step, dtype=np.float64)
        return Rollout(times=times, states=task, diverged=bool(diverged), robot_states=joints)

    def to_robot_state(self, x: ArrayLike) -> NDArray[np.float64]:
        """The joint state (q1, q2, qd1, qd2) on the elbow branch q2 in [0, pi]."""
        return inverse_kinematics(super().to_robot_state(x))

    def to_via_states(self, robot_states: ArrayLike) -> NDArray[np.float64]:
        """Task-space states of joint states (forward kinematics)."""
        return forward_kinematics(robot_states)

    def _start(self, x0: ArrayLike) -> tuple[float, float, float, float]:
        q1, q2, w1, w2 = (float(v) for v in self.to_robot_state(x0))
        return (q1, q2, w1, w2)

    def _target_start(self, target: Rollout) -> tuple[float, float, float, float]:
        if target.times.size < 2:
            raise ValueError("the target rollout needs at least one step")
        if target.robot_states is not None:
            q1, q2, w1, w2 = (float(v) for v in target.robot_states[0])
            return (q1, q2, w1, w2)
        return self._start(target.states[0])

    def rollout_rmse(self, theta: ArrayLike, target: Rollout) -> tuple[float, bool]:
        t = _as_tuple(self.as_theta(theta))
        e_rmse, diverged = _rollout_rmse_kernel(
            t,
            self._target_start(target),
            float(target.times[1] - target.times[0]),
            np.ascontiguousarray(target.states),
        )
        return float(e_rmse), bool(diverged)

    def batch_rmse(
        self, thetas: ArrayLike, target: Rollout
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        arr = np.asarray(thetas, dtype=float)
        if arr.ndim != 3 or arr.shape[1:] != self.theta_shape or not np.all(np.isfinite(arr)):
            raise ValueError(f"thetas must be finite, of shape (M, 2, 5), got {arr.shape}")
        rmse = np.empty(arr.shape[0])
        diverged = np.empty(arr.shape[0], dtype=np.bool_)
        rows = np.ascontiguousarray(arr.reshape(arr.shape[0], 10))
        start = self._target_start(target)
        step = float(target.times[1] - target.times[0])
        states = np.ascontiguousarray(target.states)
        # One contiguous chunk of controllers per thread; the kernel releases the GIL.
        bounds = [int(b) for b in np.linspace(0, rows.shape[0], min(_THREADS, rows.shape[0]) + 1)]

        def run(lo: int, hi: int) -> None:
            _batch_rmse_kernel(rows[lo:hi], start, step, states, rmse[lo:hi], diverged[lo:hi])

        with ThreadPoolExecutor(max_workers=max(1, len(bounds) - 1)) as pool:
            list(pool.map(run, bounds[:-1], bounds[1:]))
        return rmse, diverged

    def drawing(self) -> Mapping[str, Any]:
        return {
            "kind": "arm",
            "link_lengths": [L1, L2],
            "masses": [M1, M2],
            "reach": REACH,
            "coordinates": [
                {"name": c.name, "unit": c.unit, "display_unit": c.unit, "display_scale": 1.0}
                for c in self.coordinates
            ],
        }
