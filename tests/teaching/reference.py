"""Plain-Python references of the maths, written out independently of the kernels."""

from __future__ import annotations

import math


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
