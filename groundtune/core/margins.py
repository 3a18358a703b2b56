"""Stability and gain/phase margins of the feedback loop with its delay and actuator lag.

The identified closed-loop model ``x' = A(k0) x + b u`` at the gains flown ``k0``, with the
scenario's description of how the gains enter (``delta += sum sign_i k_i x_i``), gives the
open-loop airframe ``A_ol = A(k0) - b f(k0)``. At new gains ``k`` the feedback passes through
the actuator and the transport delay before it reaches the airframe::

    L(s) = -f(k) (sI - A_ol)^-1 b * exp(-tau_t s) / (tau_a s + 1)

with ``tau_a`` the actuator lag (the vehicle profile's ``actuator_tau_s``: 20 ms for the SITL's
elevator, ``sitl_bridge/fcs/actuator.py``) and ``tau_t = max(0, tau - tau_a)`` the rest of the
identified equivalent delay ``tau`` (``tau_a = 0``: all of it a pure delay; an identified delay
shorter than the lag, e.g. a noisy one, still leaves the whole lag in the loop).
The 2-state prediction ``A_ol + b f(k)`` leaves both out, so a high-gain update that it calls
stable can be unstable in the real loop. This module gives

- the closed-loop poles with the delay (a Pade approximant of order ``pade_order``) and the
  lag as extra states, and
- the gain margin (dB, at the phase crossovers of -180 deg) and the phase margin (deg, at the
  gain crossovers of |L| = 1), the worst of each over a log-spaced frequency grid.

Infinite margins mean no crossover (e.g. |L| < 1 at every frequency).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.placement import FeedbackTerm, LinearModel, feedback_row
from groundtune.errors import DataError

__all__ = ["LoopMargins", "loop_margins"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class LoopMargins:
    """The loop at the new gains, with delay and actuator lag.

    Attributes
    ----------
    poles : closed-loop poles with the Pade delay and the lag [rad/s].
    gain_margin_db : smallest gain margin [dB] (inf without a phase crossover; negative when
        the loop is already past it).
    gain_crossover_rad_s : frequency of that phase crossover [rad/s] (nan without one).
    phase_margin_deg : smallest phase margin [deg] (inf without a gain crossover).
    phase_crossover_rad_s : frequency of that gain crossover [rad/s] (nan without one).
    delay_s, actuator_tau_s : the pure delay and the lag used [s].
    """

    poles: ComplexArray
    gain_margin_db: float
    gain_crossover_rad_s: float
    phase_margin_deg: float
    phase_crossover_rad_s: float
    delay_s: float
    actuator_tau_s: float


def _pade(tau_s: float, order: int) -> tuple[FloatArray, FloatArray]:
    """Numerator and denominator (highest power first) of the Pade approximant of e^{-tau s}."""
    if tau_s <= 0.0:
        return np.array([1.0]), np.array([1.0])
    k = np.arange(order + 1)
    coef = np.array([math.factorial(2 * order - j) * math.factorial(order)
                     / (math.factorial(2 * order) * math.factorial(j)
                        * math.factorial(order - j)) for j in k])
    den = coef * tau_s ** k
    num = den * (-1.0) ** k
    return num[::-1].astype(np.float64), den[::-1].astype(np.float64)


def _companion(num: FloatArray, den: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                          float]:
    """A controllable state-space (A, B, C, D) of the proper transfer function num/den."""
    den = np.asarray(den, dtype=np.float64)
    num = np.concatenate((np.zeros(den.size - num.size), num)) / den[0]
    den = den / den[0]
    n = den.size - 1
    d = float(num[0])
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), d
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = (num[1:] - d * den[1:]).reshape(1, n)
    return a, b, c, d


def _closed_loop_poles(a_ol: FloatArray, b: FloatArray, f: FloatArray, tau_s: float,
                       tau_a: float, order: int) -> ComplexArray:
    num, den = _pade(tau_s, order)
    if tau_a > 0.0:
        den = np.polymul(den, np.array([tau_a, 1.0]))
    ad, bd, cd, dd = _companion(num, den)
    n, m = a_ol.shape[0], ad.shape[0]
    top = np.hstack((a_ol + dd * np.outer(b, f), np.outer(b, cd[0]) if m else np.zeros((n, 0))))
    bottom = np.hstack((bd @ f.reshape(1, n), ad))
    return np.linalg.eigvals(np.vstack((top, bottom))).astype(np.complex128)


def _crossings(x: FloatArray, level: float) -> list[int]:
    """Indices i where x crosses ``level`` between i and i + 1."""
    s = np.sign(x - level)
    return [int(i) for i in np.flatnonzero(s[:-1] * s[1:] <= 0.0) if s[i] != s[i + 1]]


def _interp(x: FloatArray, y: FloatArray, i: int, level: float) -> float:
    """The y at which x reaches ``level`` between samples i and i + 1."""
    dx = x[i + 1] - x[i]
    w = 0.0 if dx == 0.0 else (level - x[i]) / dx
    return float(y[i] + w * (y[i + 1] - y[i]))


def loop_margins(
    model: LinearModel,
    terms: Sequence[FeedbackTerm],
    gains_flown: Sequence[float] | FloatArray,
    gains_new: Sequence[float] | FloatArray,
    *,
    delay_s: float,
    actuator_tau_s: float = 0.0,
    omega_rad_s: tuple[float, float] = (0.05, 500.0),
    points: int = 6000,
    pade_order: int = 6,
) -> LoopMargins:
    """Poles and margins of the loop at ``gains_new`` (see the module doc)."""
    if not (math.isfinite(delay_s) and delay_s >= 0.0 and actuator_tau_s >= 0.0):
        raise DataError(f"delay {delay_s!r} s and actuator lag {actuator_tau_s!r} s must be >= 0")
    a_cl = np.asarray(model.a_matrix, dtype=np.float64)
    b = np.asarray(model.b_matrix, dtype=np.float64).reshape(-1)
    n = a_cl.shape[0]
    a_ol = a_cl - np.outer(b, feedback_row(terms, gains_flown, n))
    f = np.asarray(feedback_row(terms, gains_new, n), dtype=np.float64)
    tau_t = max(0.0, delay_s - actuator_tau_s)
    poles = _closed_loop_poles(a_ol, b, f, tau_t, actuator_tau_s, pade_order)
    w = np.logspace(math.log10(omega_rad_s[0]), math.log10(omega_rad_s[1]), points)
    eye = np.eye(n)
    plant = np.array([f @ np.linalg.solve(1j * wk * eye - a_ol, b) for wk in w])
    loop = -plant * np.exp(-1j * w * tau_t) / (1j * w * actuator_tau_s + 1.0)
    mag_db = 20.0 * np.log10(np.maximum(np.abs(loop), 1e-300))
    phase_deg = np.degrees(np.unwrap(np.angle(loop)))
    pm, w_pm = math.inf, math.nan
    for i in _crossings(mag_db, 0.0):
        margin = 180.0 + _interp(mag_db, phase_deg, i, 0.0)
        margin = (margin + 180.0) % 360.0 - 180.0
        if margin < pm:
            pm, w_pm = margin, _interp(mag_db, w, i, 0.0)
    gm, w_gm = math.inf, math.nan
    for level in np.arange(-180.0, float(phase_deg.min()) - 360.0, -360.0):
        for i in _crossings(phase_deg, float(level)):
            margin = -_interp(phase_deg, mag_db, i, float(level))
            if margin < gm:
                gm, w_gm = margin, _interp(phase_deg, w, i, float(level))
    return LoopMargins(poles, gm, w_gm, pm, w_pm, tau_t, actuator_tau_s)
