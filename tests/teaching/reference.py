"""Plain-Python references of the maths, written out independently of the kernels."""

from __future__ import annotations

import math

import numpy as np


def rk4_reference(
    k: float, d: float, x0: tuple[float, float], dt: float, n_steps: int
) -> list[tuple[float, float]]:
    """Classic RK4 for qdd = -(k sin q + d qd), every state from x0 on."""

    def f(q: float, v: float) -> tuple[float, float]:
        return v, -(k * math.sin(q) + d * v)

    q, v = x0
    states = [(q, v)]
    for _ in range(n_steps):
        a = f(q, v)
        b = f(q + dt / 2 * a[0], v + dt / 2 * a[1])
        c = f(q + dt / 2 * b[0], v + dt / 2 * b[1])
        e = f(q + dt * c[0], v + dt * c[1])
        q += dt / 6 * (a[0] + 2 * b[0] + 2 * c[0] + e[0])
        v += dt / 6 * (a[1] + 2 * b[1] + 2 * c[1] + e[1])
        states.append((q, v))
    return states


def arm_rk4_reference(
    theta: np.ndarray, joints0: np.ndarray, dt: float, n_steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Classic RK4 in joint space of the two-link arm of SPEC section 6, in plain numpy.

    l1 = l2 = 1 m, m1 = m2 = 1 kg: M(q) qdd = J(q)^T Theta (p, pd, 1). Returns the joint
    states (q1, q2, qd1, qd2) and the task-space states (px, py, pxd, pyd), every step.
    """

    def kinematics(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = q[0], q[0] + q[1]
        p = np.array([np.cos(a) + np.cos(b), np.sin(a) + np.sin(b)])
        J = np.array([[-np.sin(a) - np.sin(b), -np.sin(b)], [np.cos(a) + np.cos(b), np.cos(b)]])
        return p, J

    def f(x: np.ndarray) -> np.ndarray:
        q, qd = x[:2], x[2:]
        p, J = kinematics(q)
        force = theta @ np.concatenate((p, J @ qd, [1.0]))
        c2 = np.cos(q[1])
        M = np.array([[1.0 + (2.0 + 2.0 * c2), 1.0 + c2], [1.0 + c2, 1.0]])
        return np.concatenate((qd, np.linalg.solve(M, J.T @ force)))

    x = np.array(joints0, dtype=float)
    joints = [x]
    for _ in range(n_steps):
        a = f(x)
        b = f(x + dt / 2 * a)
        c = f(x + dt / 2 * b)
        e = f(x + dt * c)
        x = x + dt / 6 * (a + 2 * b + 2 * c + e)
        joints.append(x)
    joint_states = np.array(joints)
    task = []
    for state in joint_states:
        p, J = kinematics(state[:2])
        task.append(np.concatenate((p, J @ state[2:])))
    return joint_states, np.array(task)
