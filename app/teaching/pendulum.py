"""The learner robot: a pendulum driven by a LiP controller, integrated with classic RK4.

The closed loop is m l^2 qdd = -u with u = theta^T phi(x) = k sin q + d qd and m = 1 kg,
l = 1 m, so qdd = -(k sin q + d qd); theta* = (g/l, 0) is the free pendulum (SPEC
section 1). Two compiled kernels share one RK4 step: a serial one that records every
state (one rollout, cheap to compile, for the web server) and a parallel one that runs
many controllers at once and accumulates E_RMSE against a stored target on the fly, so
a study never holds the states of its learnt rollouts.

Divergence rule: a learnt controller can be unstable. When a step would take |q| or
|qd| beyond :data:`DIVERGENCE_BOUND`, the rollout is marked diverged and its state is
held at the last state inside the bound for the rest of the rollout, so no NaN or inf
can come out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    # Only for annotations: the skills validate themselves against the robots, whose
    # modules import this one.
    from app.teaching.skills import Skill

DIVERGENCE_BOUND = 1e6
"""|q| and |qd| beyond this mark a rollout as diverged (SPEC section 1)."""

DEFAULT_DT = 1e-4
"""The paper's 10 kHz sampling rate."""

_BLOCK = 64
"""Rollouts per parallel task; the innermost loop runs across a block (SIMD-friendly)."""


@dataclass(frozen=True)
class Rollout:
    """A rollout on the grid t_s = s dt, s = 0..S.

    Attributes
    ----------
    times : ndarray, shape (S+1,)
    states : ndarray, shape (S+1, n)
        Via-point states: rows (q, qd) for the pendulum, (px, py, pxd, pyd) for the arm;
        row 0 is the start state.
    diverged : bool
        True when the divergence rule held the state (see the module docstring).
    robot_states : ndarray, shape (S+1, n), optional
        The robot's own integration state when it differs from the via-point state of
        ``states`` (the arm's joint angles and velocities); None for the pendulum.
    """

    times: NDArray[np.float64]
    states: NDArray[np.float64]
    diverged: bool
    robot_states: NDArray[np.float64] | None = None


# sin for the kernels. libm's sin is a scalar call that blocks SIMD and is most of an RK4
# step; this branch-free version vectorises (about 2x faster per rollout on AVX-512) and
# is within 1 ulp of libm on |x| <= 1e6. Cody-Waite reduction x = n pi + r with pi split
# as in fdlibm (the first part has 33 significant bits, so n * _PI_1 is exact for
# |n| < 2^20, i.e. |x| < 3.3e6), then the Taylor series of sin r on |r| <= pi/2 to r^23
# (truncation (pi/2)^25 / 25! < 1e-20) and the sign (-1)^n.
_PI_1 = 2 * 1.57079632673412561417e00
_PI_2 = 2 * 6.07710050630396597660e-11
_PI_3 = 2 * 2.02226624879595063154e-21
_SIN_TAYLOR = tuple((-1) ** i / math.factorial(2 * i + 1) for i in range(11, -1, -1))


@numba.njit(cache=True, inline="always")
def _sin(x: float) -> float:
    n = np.rint(x * (1.0 / math.pi))
    r = ((x - n * _PI_1) - n * _PI_2) - n * _PI_3
    r2 = r * r
    poly = 0.0
    for coefficient in _SIN_TAYLOR:
        poly = poly * r2 + coefficient
    half = 0.5 * n
    value: float = r * poly * (1.0 - 4.0 * (half - math.floor(half)))
    return value


@numba.njit(cache=True, inline="always")
def _rk4_step(q: float, v: float, k: float, d: float, dt: float) -> tuple[float, float]:
    # One classic RK4 step of qdd = -(k sin q + d qd); the reference tests spell out the
    # same arithmetic in plain Python.
    k1q = v
    k1v = -(k * _sin(q) + d * v)
    q2 = q + 0.5 * dt * k1q
    v2 = v + 0.5 * dt * k1v
    k2q = v2
    k2v = -(k * _sin(q2) + d * v2)
    q3 = q + 0.5 * dt * k2q
    v3 = v + 0.5 * dt * k2v
    k3q = v3
    k3v = -(k * _sin(q3) + d * v3)
    q4 = q + dt * k3q
    v4 = v + dt * k3v
    k4q = v4
    k4v = -(k * _sin(q4) + d * v4)
    return (
        q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q),
        v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
    )


@numba.njit(cache=True, nogil=True)
def _rollout_kernel(
    k: float, d: float, q0: float, v0: float, dt: float, states: NDArray[np.float64]
) -> bool:
    q = q0
    v = v0
    states[0, 0] = q
    states[0, 1] = v
    for i in range(1, states.shape[0]):
        qn, vn = _rk4_step(q, v, k, d, dt)
        if not (abs(qn) <= DIVERGENCE_BOUND and abs(vn) <= DIVERGENCE_BOUND):
            # From the held state the same step leaves the bound again: hold it to the end.
            states[i:, 0] = q
            states[i:, 1] = v
            return True
        q = qn
        v = vn
        states[i, 0] = q
        states[i, 1] = v
    return False


@numba.njit(cache=True, nogil=True)
def _rollout_rmse_kernel(
    k: float,
    d: float,
    q0: float,
    v0: float,
    dt: float,
    target: NDArray[np.float64],
) -> tuple[float, bool]:
    # The arithmetic of one lane of _batch_rmse_kernel, so both give the same E_RMSE. The
    # target's states are read in place (rows (q, qd)): copying out its two columns cost a
    # submission more CPU than the rest of its numpy work.
    n = target.shape[0] - 1
    q = q0
    v = v0
    acc = 0.0
    diverged = False
    for i in range(1, n + 1):
        qn, vn = _rk4_step(q, v, k, d, dt)
        if (abs(qn) <= DIVERGENCE_BOUND) & (abs(vn) <= DIVERGENCE_BOUND):
            q = qn
            v = vn
        else:
            diverged = True
        eq = q - target[i, 0]
        ev = v - target[i, 1]
        acc += math.sqrt(eq * eq + ev * ev)
    return acc / n, diverged


@numba.njit(cache=True, parallel=True)
def _batch_rmse_kernel(
    ks: NDArray[np.float64],
    ds: NDArray[np.float64],
    q0: float,
    v0: float,
    dt: float,
    target_q: NDArray[np.float64],
    target_v: NDArray[np.float64],
    rmse: NDArray[np.float64],
    diverged: NDArray[np.bool_],
) -> None:
    m = ks.size
    n = target_q.size - 1
    for b in numba.prange((m + _BLOCK - 1) // _BLOCK):
        lo = b * _BLOCK
        width = min(m, lo + _BLOCK) - lo
        kk = ks[lo : lo + width]
        dd = ds[lo : lo + width]
        q = np.full(width, q0)
        v = np.full(width, v0)
        acc = np.zeros(width)
        out = np.zeros(width, dtype=np.bool_)
        for i in range(1, n + 1):
            tq = target_q[i]
            tv = target_v[i]
            for j in range(width):
                qn, vn = _rk4_step(q[j], v[j], kk[j], dd[j], dt)
                inside = (abs(qn) <= DIVERGENCE_BOUND) & (abs(vn) <= DIVERGENCE_BOUND)
                if inside:
                    q[j] = qn
                    v[j] = vn
                else:
                    out[j] = True
                eq = q[j] - tq
                ev = v[j] - tv
                acc[j] += math.sqrt(eq * eq + ev * ev)
        for j in range(width):
            rmse[lo + j] = acc[j] / n
            diverged[lo + j] = out[j]


def _n_steps(duration: float, dt: float) -> int:
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt}")
    if not (math.isfinite(duration) and duration >= dt):
        raise ValueError(f"duration must be finite and at least dt = {dt}, got {duration}")
    return round(duration / dt)


def _as_theta(theta: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(theta, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"theta must be two finite numbers (k, d), got {theta!r}")
    return arr


def _as_start(x0: ArrayLike) -> tuple[float, float]:
    arr = np.asarray(x0, dtype=float)
    if arr.shape != (2,) or not np.all(np.abs(arr) <= DIVERGENCE_BOUND):
        raise ValueError(f"x0 must be a state (q, qd) with |q|, |qd| <= 1e6, got {x0!r}")
    return float(arr[0]), float(arr[1])


def simulate_rollout(
    theta: ArrayLike,
    x0: ArrayLike = (math.pi / 2, 0.0),
    duration: float = 3.0,
    dt: float = DEFAULT_DT,
) -> Rollout:
    """Roll out the controller u = k sin q + d qd with classic RK4.

    Integrates qdd = -(k sin q + d qd) from ``x0`` for S = round(duration / dt) steps;
    the divergence rule of the module docstring applies.

    Parameters
    ----------
    theta : array_like, shape (2,)
        The controller (k, d).
    x0 : array_like, shape (2,), default (pi/2, 0)
    duration : float, default 3.0
        Seconds.
    dt : float, default 1e-4
        Step (10 kHz).

    Returns
    -------
    Rollout
    """
    k, d = _as_theta(theta)
    q0, v0 = _as_start(x0)
    n = _n_steps(duration, dt)
    states = np.empty((n + 1, 2))
    diverged = _rollout_kernel(float(k), float(d), q0, v0, float(dt), states)
    times = np.asarray(np.arange(n + 1) * dt, dtype=np.float64)
    return Rollout(times=times, states=states, diverged=bool(diverged))


@lru_cache(maxsize=32)
def target_rollout(skill: Skill) -> Rollout:
    """The rollout of ``skill``'s own controller theta* from its start state, computed once.

    A skill of another robot (the arm) is rolled out by that robot, with its own step.
    The arrays are read-only because every caller shares them.
    """
    if skill.robot == "pendulum":
        rollout = simulate_rollout(skill.theta_star, skill.x0, skill.duration)
    else:
        rollout = skill.robot_model.simulate(skill.theta_star_matrix, skill.x0, skill.duration)
    for array in (rollout.times, rollout.states, rollout.robot_states):
        if array is not None:
            array.flags.writeable = False
    return rollout


def rollout_rmse(theta: ArrayLike, target: Rollout) -> tuple[float, bool]:
    """E_RMSE (eq. rmse) of one controller against ``target``, and whether it diverged.

    The serial twin of :func:`batch_rmse` (the same arithmetic, so the same numbers):
    theta = (k, d) is rolled out from the target's start state on its time grid and
    E_RMSE = (1/S) sum_{s=1}^{S} ||x_s - x^_s|| is accumulated as it integrates, without
    storing the learnt states. Equal to ``rmse_error(target.states,
    simulate_rollout(theta, ...).states)`` up to the order of the summation.

    Parameters
    ----------
    theta : array_like, shape (2,)
    target : Rollout
        For instance :func:`target_rollout` of a skill.

    Returns
    -------
    e_rmse : float
    diverged : bool
    """
    k, d = _as_theta(theta)
    if target.times.size < 2:
        raise ValueError("the target rollout needs at least one step")
    q0, v0 = _as_start(target.states[0])
    e_rmse, diverged = _rollout_rmse_kernel(
        float(k),
        float(d),
        q0,
        v0,
        float(target.times[1] - target.times[0]),
        np.ascontiguousarray(target.states),
    )
    return float(e_rmse), bool(diverged)


def batch_rmse(thetas: ArrayLike, target: Rollout) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """E_RMSE (eq. rmse) of many controllers against one target rollout, in parallel.

    Each row theta_j = (k_j, d_j) is rolled out from the target's start state on the
    target's time grid; E_RMSE_j = (1/S) sum_{s=1}^{S} ||x_s - x^_{j,s}|| is accumulated
    during integration, so memory is O(M) and not O(M S).

    Parameters
    ----------
    thetas : array_like, shape (M, 2)
    target : Rollout
        For instance :func:`target_rollout` of a skill.

    Returns
    -------
    e_rmse : ndarray, shape (M,)
    diverged : ndarray of bool, shape (M,)
    """
    arr = np.asarray(thetas, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        raise ValueError(f"thetas must be finite rows (k, d), shape (M, 2), got {arr.shape}")
    if target.times.size < 2:
        raise ValueError("the target rollout needs at least one step")
    q0, v0 = _as_start(target.states[0])
    rmse = np.empty(arr.shape[0])
    diverged = np.empty(arr.shape[0], dtype=np.bool_)
    _batch_rmse_kernel(
        np.ascontiguousarray(arr[:, 0]),
        np.ascontiguousarray(arr[:, 1]),
        q0,
        v0,
        float(target.times[1] - target.times[0]),
        np.ascontiguousarray(target.states[:, 0]),
        np.ascontiguousarray(target.states[:, 1]),
        rmse,
        diverged,
    )
    return rmse, diverged


def downsample_rollout(
    rollout: Rollout, fps: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Frames of ``rollout`` at ``fps`` frames per second, for playback.

    Frame f is the stored state nearest to t = f / fps, for f = 0..floor(T fps) where T
    is the rollout's duration; the first frame is the start state.

    Returns
    -------
    times, q, qd : ndarray, each of shape (F,)
    """
    index = frame_indices(rollout, fps)
    return rollout.times[index], rollout.states[index, 0], rollout.states[index, 1]


def frame_indices(rollout: Rollout, fps: float) -> NDArray[np.int64]:
    """The rows of ``rollout`` that :func:`downsample_rollout` plays at ``fps``: frame f is
    the stored state nearest to t = f / fps, for f = 0..floor(T fps)."""
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite number > 0, got {fps}")
    dt = float(rollout.times[1] - rollout.times[0])
    duration = float(rollout.times[-1])
    frame_times = np.arange(math.floor(duration * fps + 1e-9) + 1) / fps
    index: NDArray[np.int64] = np.minimum(
        np.rint(frame_times / dt).astype(np.int64), rollout.times.size - 1
    )
    return index
