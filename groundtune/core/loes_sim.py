"""Simulation of the short-period LOES itself, for tests, benchmarks and example files.

The linear model of :mod:`groundtune.core.loes` (``x = [alpha, q]`` perturbations, input the stick
delayed by ``tau``) is integrated exactly for a piecewise-linear input (first-order hold) on a fine
step, then sampled at the record step. The stick is the excitation sampled by
:func:`groundtune.core.excitation.sample` (itself piecewise linear on its own grid), so no
zero-order-hold delay of half a step is introduced. The accelerometer follows the kinematics the
``"az"`` form assumes: ``a_z = (V0 / g) (alpha_dot - q)`` plus its trim value. The elevator is
``delta = delta_trim + eta(t - tau) - k_alpha (alpha - alpha_trim) - k_q q`` (with zero gains a
pure delayed stick). Noise is added separately by :func:`add_noise` with an explicit generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import linalg

from groundtune.core.excitation import ExcitationSignal, sample
from groundtune.core.loes import G0_M_S2, a_matrix, b_matrix
from groundtune.core.record import ShortPeriodRecord

__all__ = ["Trim", "NoiseLevels", "simulate_loes", "add_noise"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Trim:
    """Trim values of the record's signals (SI, az in g)."""

    alpha_rad: float = 0.0436
    q_rad_s: float = 0.0
    az_g: float = -1.0
    eta_rad: float = 0.0
    delta_rad: float = -0.02


@dataclass(frozen=True)
class NoiseLevels:
    """White Gaussian measurement noise, one sigma per signal (defaults: Ultra Stick 120 notes)."""

    alpha_rad: float = float(np.deg2rad(0.15))
    q_rad_s: float = float(np.deg2rad(0.4))
    az_g: float = 0.03
    eta_rad: float = 0.0
    delta_rad: float = float(np.deg2rad(0.1))


def simulate_loes(
    theta: FloatArray,
    tau_s: float,
    excitation: ExcitationSignal,
    *,
    dt_s: float = 0.02,
    lead_s: float = 1.0,
    tail_s: float = 1.0,
    v0_m_s: float = 24.384,
    fine_steps: int = 20,
    gains: tuple[float, float] = (0.0, 0.0),
    trim: Trim = Trim(),
) -> ShortPeriodRecord:
    """Noise-free record of the LOES driven by ``excitation`` (starting after ``lead_s``).

    Parameters
    ----------
    theta : (6,) [L_alpha, L_q, L_eta, M_alpha, M_q, M_eta] (A is the closed-loop matrix).
    tau_s : input delay [s].
    excitation : stick signal; ``eta(t) = sample(excitation, t - lead_s)``.
    dt_s : record step [s]; the integration step is ``dt_s / fine_steps``.
    lead_s, tail_s : quiet time before and after the excitation [s].
    v0_m_s : trim airspeed [m/s].
    gains : (k_alpha, k_q) used only to form the reported elevator.
    trim : trim values added to the perturbations.
    """
    duration = lead_s + float(excitation.t_s[-1]) + tail_s
    n = int(round(duration / dt_s)) + 1
    h = dt_s / fine_steps
    t_fine = np.arange((n - 1) * fine_steps + 1, dtype=np.float64) * h
    u_fine = sample(excitation, t_fine - lead_s - tau_s)
    x_fine = _foh_response(a_matrix(theta), b_matrix(theta)[:, 0], u_fine, h)
    x = x_fine[::fine_steps]
    u = u_fine[::fine_steps]
    t = t_fine[::fine_steps]
    x_dot = x @ a_matrix(theta).T + np.outer(u, b_matrix(theta)[:, 0])
    az = (v0_m_s / G0_M_S2) * (x_dot[:, 0] - x[:, 1])
    delta = u - gains[0] * x[:, 0] - gains[1] * x[:, 1]
    return ShortPeriodRecord(
        t_s=t,
        alpha_rad=x[:, 0] + trim.alpha_rad,
        q_rad_s=x[:, 1] + trim.q_rad_s,
        az_g=az + trim.az_g,
        eta_rad=sample(excitation, t - lead_s) + trim.eta_rad,
        delta_rad=delta + trim.delta_rad,
        v0_m_s=v0_m_s,
    )


def add_noise(
    record: ShortPeriodRecord, noise: NoiseLevels, rng: np.random.Generator
) -> ShortPeriodRecord:
    """A copy of ``record`` with white Gaussian noise of the given sigmas added."""
    n = record.t_s.size

    def noisy(x: FloatArray, sigma: float) -> FloatArray:
        return np.asarray(x + sigma * rng.standard_normal(n), dtype=np.float64)

    return ShortPeriodRecord(
        t_s=record.t_s,
        alpha_rad=noisy(record.alpha_rad, noise.alpha_rad),
        q_rad_s=noisy(record.q_rad_s, noise.q_rad_s),
        az_g=noisy(record.az_g, noise.az_g),
        eta_rad=noisy(record.eta_rad, noise.eta_rad),
        delta_rad=noisy(record.delta_rad, noise.delta_rad),
        v0_m_s=record.v0_m_s,
    )


def _foh_response(a: FloatArray, b: FloatArray, u: FloatArray, h: float) -> FloatArray:
    """States for an input linear between samples, exact (matrix exponential), x(0) = 0."""
    n = a.shape[0]
    big = np.zeros((n + 2, n + 2))
    big[:n, :n] = a
    big[:n, n] = b
    big[n, n + 1] = 1.0
    e = linalg.expm(big * h)
    phi, g0, g1 = e[:n, :n], e[:n, n], e[:n, n + 1] / h
    du = np.diff(u)
    drive = np.outer(u[:-1], g0) + np.outer(du, g1)
    x = np.zeros((u.size, n))
    for k in range(u.size - 1):
        x[k + 1] = phi @ x[k] + drive[k]
    return x
