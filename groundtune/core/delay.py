"""Equivalent time delay between the measured stick and the measured elevator.

Model (frequency-domain output error on the identification band):

    delta(omega) = K eta(omega) exp(-j omega tau) + v(omega),

with the transforms ``eta``, ``delta`` of the trimmed signals, a real gain ``K`` (closed form for
each ``tau``: ``K(tau) = Re(sum u^H delta) / sum |u|^2`` with ``u = eta exp(-j omega tau)``;
it absorbs a stick/elevator scale mismatch and is 1 for a pure delay) and the delay ``tau``.
``tau`` minimises the variable-projection cost ``J(tau) = sum |delta - K(tau) u(tau)|^2``.

``J(tau)`` is multimodal (each frequency contributes a term of period ``1/f``), so the search
starts from the lag of the peak of the time-domain cross-correlation of ``delta`` with ``eta``
(refined to a fraction of a sample by a parabola through the peak) and is a bounded scalar
search within a quarter period of ``f_max`` around it (the *search window*). The start is
sign-independent: the peak of ``|correlation|``, or of ``sign * correlation`` when the sign of
the stick-to-elevator gain is declared, so a negatively correlated pair (a reversed elevator
convention) starts at its lag, not at the edge of the lag range. Every step stays inside the
search window: the final Gauss-Newton refinement is clipped to it, and when the bounded search
ends on the window's edge (``J`` has no interior minimum there) the estimate is refused with
an :class:`~groundtune.errors.IdentificationError` naming the cost, instead of returning a
delay the data do not support. The standard error comes from the
Gauss-Newton information of ``[K, tau]`` with the sensitivities ``[u, K du/dtau]`` and
``s2 = sum |r|^2 / (2M - 2)`` (see :mod:`groundtune.core.regression`).

What this estimates is the **stick-to-elevator delay** (actuator and transport). The LOES
equivalent delay of the closed-loop responses is a different quantity, fitted with the LOES by
:mod:`groundtune.core.es_match`; :mod:`groundtune.core.identify` reports both, each by name.

Finite record: ``eta(w) exp(-j w tau)`` is the transform of the delayed stick over ``[0, T]`` only
if the stick is at trim near both ends. When the samples are given, :func:`delayed_input` uses
the exact finite-record form

    u(w) = integral_0^T eta(t - tau) exp(-j w t) dt
         = exp(-j w tau) [eta(w) - I(T - tau, T) + I(-tau, 0)],
    I(a, b) = integral_a^b eta(s) exp(-j w s) ds,

with the stick interpolated linearly between samples and held at its end values outside the
record (trapezoid rule on the short edge pieces), and
``du/dtau = -(j w u + eta(T - tau) exp(-j w T) - eta(-tau))``.

In closed loop the elevator also carries the feedback, so ``delta`` is not a delayed ``eta``;
the paper estimates ``tau`` on the open-loop first maneuver and then holds it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, signal

from groundtune.core.regression import complex_least_squares
from groundtune.errors import IdentificationError

__all__ = [
    "DelayEstimate",
    "estimate_delay",
    "cross_correlation_lag",
    "held_delay",
    "delayed_input",
    "delayed_input_rate",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_TAU_XATOL_S = 1e-10  # tolerance of the bounded search on tau [s]
_EDGE_NODES = 33  # trapezoid nodes for the record-edge pieces of a delayed transform
_EDGE_FRACTION = 1e-4  # a minimum this close (relative to the window) to its edge is refused


@dataclass(frozen=True)
class DelayEstimate:
    """Equivalent delay stick -> elevator.

    Attributes
    ----------
    tau_s : delay [s].
    se_s : its standard error [s] (0 when held).
    gain : the gain K of ``delta = K eta exp(-j omega tau)`` (1 when held).
    gain_se : standard error of ``gain``.
    estimated : False if the delay was given (held), True if estimated.
    tau_start_s : cross-correlation start of the search [s] (NaN when held).
    """

    tau_s: float
    se_s: float
    gain: float = 1.0
    gain_se: float = 0.0
    estimated: bool = False
    tau_start_s: float = float("nan")


def held_delay(tau_s: float) -> DelayEstimate:
    """A delay fixed by the caller (not estimated): ``se_s = 0``."""
    if not (np.isfinite(tau_s) and abs(tau_s) < 10.0):
        raise IdentificationError(f"held delay must be finite and below 10 s, got {tau_s!r}")
    return DelayEstimate(tau_s=float(tau_s), se_s=0.0)


def cross_correlation_lag(
    eta: FloatArray, delta: FloatArray, dt_s: float, max_lag_s: float, sign: int | None = None
) -> float:
    """Lag in ``[0, max_lag_s]`` of the peak cross-correlation of ``delta`` with ``eta`` [s].

    The signals are mean-removed; the integer-sample peak is refined by a parabola. The peak is
    that of ``|correlation|`` (``sign=None``), or of ``sign * correlation`` for a declared sign
    (+1 or -1) of the stick-to-elevator gain.
    """
    if sign not in (None, 1, -1):
        raise IdentificationError(f"declared correlation sign must be +1, -1 or None, got {sign!r}")
    a = np.asarray(eta, dtype=np.float64) - np.mean(eta)
    b = np.asarray(delta, dtype=np.float64) - np.mean(delta)
    corr = signal.correlate(b, a, mode="full", method="auto")
    lags = signal.correlation_lags(b.size, a.size, mode="full")
    keep = (lags >= 0) & (lags <= max(1, int(round(max_lag_s / dt_s))))
    c, lg = corr[keep], lags[keep]
    c = np.abs(c) if sign is None else sign * c
    i = int(np.argmax(c))
    shift = 0.0
    if 0 < i < c.size - 1:
        denom = c[i - 1] - 2.0 * c[i] + c[i + 1]
        shift = 0.5 * (c[i - 1] - c[i + 1]) / denom if denom < 0.0 else 0.0
    return float((lg[i] + shift) * dt_s)


def delayed_input(
    eta_f: ComplexArray,
    freq_hz: FloatArray,
    tau_s: float,
    eta_samples: FloatArray | None = None,
    dt_s: float | None = None,
) -> ComplexArray:
    """Transform over ``[0, T]`` of the stick delayed by ``tau_s`` (see module docstring).

    Without samples, the plain ``eta(w) exp(-j w tau)`` (exact only for a stick at trim near
    both ends of the record).
    """
    omega = 2.0 * np.pi * np.asarray(freq_hz, dtype=np.float64)
    shift = np.exp(-1j * omega * tau_s)
    if eta_samples is None or dt_s is None or tau_s == 0.0:
        return np.asarray(eta_f * shift, dtype=np.complex128)
    t_end = (eta_samples.size - 1) * dt_s
    edges = _edge_integral(eta_samples, dt_s, omega, -tau_s, 0.0) - _edge_integral(
        eta_samples, dt_s, omega, t_end - tau_s, t_end
    )
    return np.asarray(shift * (eta_f + edges), dtype=np.complex128)


def delayed_input_rate(
    u: ComplexArray,
    freq_hz: FloatArray,
    tau_s: float,
    eta_samples: FloatArray | None = None,
    dt_s: float | None = None,
) -> ComplexArray:
    """d u / d tau of :func:`delayed_input` ``u`` (with the record-edge terms if sampled)."""
    omega = 2.0 * np.pi * np.asarray(freq_hz, dtype=np.float64)
    if eta_samples is None or dt_s is None:
        return np.asarray(-1j * omega * u, dtype=np.complex128)
    t = np.arange(eta_samples.size) * dt_s
    at_end = float(np.interp(t[-1] - tau_s, t, eta_samples))
    at_start = float(np.interp(-tau_s, t, eta_samples))
    return np.asarray(
        -(1j * omega * u + at_end * np.exp(-1j * omega * t[-1]) - at_start), dtype=np.complex128
    )


def _edge_integral(
    samples: FloatArray, dt_s: float, omega: FloatArray, a: float, b: float
) -> ComplexArray:
    """``integral_a^b eta(s) exp(-j w s) ds`` (signed), eta linear, held outside the record."""
    s = np.linspace(a, b, _EDGE_NODES)
    t = np.arange(samples.size) * dt_s
    values = np.interp(s, t, samples)
    integrand = values[None, :] * np.exp(-1j * np.outer(omega, s))
    return np.asarray(np.trapezoid(integrand, s, axis=1), dtype=np.complex128)


def estimate_delay(
    eta_f: ComplexArray,
    delta_f: ComplexArray,
    freq_hz: FloatArray,
    tau_start_s: float,
    *,
    eta_samples: FloatArray | None = None,
    dt_s: float | None = None,
    coloured: bool = False,
    bandwidth: int = 0,
) -> DelayEstimate:
    """Frequency-domain output-error estimate of the delay, started from ``tau_start_s``.

    Parameters
    ----------
    eta_f, delta_f : (M,) transforms of the trimmed stick and elevator on ``freq_hz``.
    freq_hz : (M,) frequency grid [Hz].
    tau_start_s : start of the search [s], e.g. :func:`cross_correlation_lag`.
    eta_samples, dt_s : the trimmed stick samples and their interval [s], for the exact
        finite-record delayed transform (optional).
    coloured, bandwidth : coloured-residual standard error (see :mod:`.regression`).

    Returns
    -------
    DelayEstimate
    """
    eta_power = float(np.sum(np.abs(eta_f) ** 2))
    if not eta_power > 0.0:
        raise IdentificationError("the stick has no power in the band: the delay is undefined")
    half_width = 0.25 / float(np.max(freq_hz))

    def shifted(tau: float) -> ComplexArray:
        return delayed_input(eta_f, freq_hz, tau, eta_samples, dt_s)

    def cost(tau: float) -> float:
        u = shifted(tau)
        k = float(np.real(np.vdot(u, delta_f))) / float(np.sum(np.abs(u) ** 2))
        return float(np.sum(np.abs(delta_f - k * u) ** 2))

    window = (tau_start_s - half_width, tau_start_s + half_width)
    result = optimize.minimize_scalar(
        cost, bounds=window, method="bounded", options={"xatol": _TAU_XATOL_S}
    )
    tau = float(result.x)
    _require_interior(cost, tau, window)
    u = shifted(tau)
    rate = delayed_input_rate(u, freq_hz, tau, eta_samples, dt_s)
    return _with_standard_error(delta_f, u, rate, tau, tau_start_s, coloured, bandwidth, window)


def _require_interior(cost: Callable[[float], float], tau: float,
                      window: tuple[float, float]) -> None:
    """Refuse a delay on the edge of its search window (no interior minimum of J)."""
    lo, hi = window
    edge = _EDGE_FRACTION * (hi - lo)
    if tau - lo < edge or hi - tau < edge:
        raise IdentificationError(
            f"the stick-to-elevator delay cost J(tau) = sum |delta - K eta e^(-j w tau)|^2 has "
            f"no interior minimum in the search window [{lo:.4g}, {hi:.4g}] s (minimum on the "
            f"edge at tau = {tau:.4g} s, J = {cost(tau):.4g}): the elevator does not follow "
            "the stick with a delay inside the window")


def _with_standard_error(
    delta_f: ComplexArray,
    u: ComplexArray,
    rate: ComplexArray,
    tau: float,
    tau_start_s: float,
    coloured: bool,
    bandwidth: int,
    window: tuple[float, float],
) -> DelayEstimate:
    """Gauss-Newton covariance of ``[K, tau]`` at the optimum (one linearised step, kept
    inside the search window)."""
    gain = float(np.real(np.vdot(u, delta_f))) / float(np.sum(np.abs(u) ** 2))
    sens = np.column_stack([u, gain * rate])
    linear = complex_least_squares(
        sens, delta_f - gain * u + sens[:, 0] * gain, coloured=coloured, bandwidth=bandwidth
    )
    return DelayEstimate(
        tau_s=float(np.clip(tau + float(linear.theta[1]), window[0], window[1])),
        se_s=float(np.sqrt(linear.cov[1, 1])),
        gain=float(linear.theta[0]),
        gain_se=float(np.sqrt(linear.cov[0, 0])),
        estimated=True,
        tau_start_s=float(tau_start_s),
    )
