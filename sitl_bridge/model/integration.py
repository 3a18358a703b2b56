"""Fixed-step fourth-order Runge–Kutta on plain lists of floats."""

from __future__ import annotations

from collections.abc import Callable, Sequence

__all__ = ["rk4_step"]

Derivative = Callable[[float, Sequence[float]], list[float]]


def rk4_step(f: Derivative, t: float, x: Sequence[float], h: float) -> list[float]:
    """One RK4 step of ``dx/dt = f(t, x)`` from ``t`` to ``t + h`` [s].

    ``f`` receives the stage time, so time-varying inputs can be interpolated inside the step.
    """
    k1 = f(t, x)
    h2 = 0.5 * h
    k2 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k1, strict=True)])
    k3 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k2, strict=True)])
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3, strict=True)])
    h6 = h / 6.0
    return [xi + h6 * (a + 2.0 * (b + c) + d)
            for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)]
