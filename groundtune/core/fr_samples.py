"""One signal's samples at their own times (:mod:`.freqresp`): transform, trim and ends.

**Samples at their own times.** Each signal comes with its own time stamps (gaps and uneven
spacing allowed). Uniform samples: the trapezoid rule (a DFT at the chosen frequencies),
``X(omega) = sum_n w_n x_n exp(-j omega (t_n - t_0))``, ``w_n = (t_{n+1} - t_{n-1}) / 2``
(half intervals at the ends). Uneven samples: the integral of the cubic spline through them
(a quadrature rule, linear in the samples; the trapezoid rule over gaps, which interpolates
linearly, costs ~3 % on zeta at 0.04-s gaps). No resampled signal is used as data. Time is
measured from the first stick sample ``t_0``; ``T`` is the stick record's span. Each signal
has its start value (mean of the samples in its first :data:`TRIM_SPAN_S`) removed; any
remaining constant is absorbed by the transient terms of :mod:`.es_match`.

**What one signal's samples say** besides their transform: the start value (:func:`start_value`,
the trim), the value and rate at the end (:func:`end_fit`: a quadratic fit over the last
:data:`TRIM_SPAN_S`), the white-noise sigma (:func:`noise_sigma`), the pitch change over the
record (:func:`pitch_change`), and for the stick its active span (:func:`stick_activity`) and
the quiet samples outside it (:func:`quiet_samples`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import interpolate

from groundtune.core.fourier import white_noise_sigma
from groundtune.errors import DataError

__all__ = [
    "TRIM_SPAN_S",
    "QUIET_FRACTION",
    "Samples",
    "trapezoid_weights",
    "nonuniform_transform",
    "start_value",
    "end_value",
    "end_fit",
    "pitch_change",
    "stick_activity",
    "quiet_samples",
    "noise_sigma",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

TRIM_SPAN_S = 0.2  # start values are averaged over this span [s]
QUIET_FRACTION = 0.01  # stick "quiet": within this fraction of its peak excursion
_SPLINE_REFINE = 4  # sub-grid points per sample interval for uneven samples


@dataclass(frozen=True)
class Samples:
    """One signal's samples at their own (strictly increasing) times [s]."""

    t_s: FloatArray
    values: FloatArray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        x = np.asarray(self.values, dtype=np.float64)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", x)
        if t.ndim != 1 or t.shape != x.shape or t.size < 8:
            raise DataError(f"samples need matching 1-D time and values (>= 8), got {t.shape}, "
                            f"{x.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise DataError("samples contain NaN or infinite values")
        if np.any(np.diff(t) <= 0.0):
            raise DataError("sample times must be strictly increasing")


def trapezoid_weights(t_s: FloatArray) -> FloatArray:
    """Trapezoid weights ``(t_{n+1} - t_{n-1}) / 2`` of raw sample times (halves at the ends)."""
    t = np.asarray(t_s, dtype=np.float64)
    w = np.empty_like(t)
    w[1:-1] = 0.5 * (t[2:] - t[:-2])
    w[0] = 0.5 * (t[1] - t[0])
    w[-1] = 0.5 * (t[-1] - t[-2])
    return w


def nonuniform_transform(t_s: FloatArray, x: FloatArray, freq_hz: FloatArray,
                         t0_s: float) -> ComplexArray:
    """Finite transform of raw samples (see the module docstring).

    Uniform samples: the trapezoid rule ``sum_n w_n x_n exp(-j omega (t_n - t0))``. Uneven
    ones: the exact integral of the cubic spline through the samples (a quadrature rule,
    linear in the samples; nothing is resampled for later use), evaluated by the trapezoid
    rule on a sub-grid of :data:`_SPLINE_REFINE` points per sample interval.
    """
    t = np.asarray(t_s, dtype=np.float64)
    omega = 2.0 * np.pi * np.asarray(freq_hz, dtype=np.float64)
    steps = np.diff(t)
    if np.max(steps) - np.min(steps) > 1e-6 * np.mean(steps):
        fine = np.linspace(t[0], t[-1], _SPLINE_REFINE * (t.size - 1) + 1)
        x = interpolate.CubicSpline(t, x)(fine)
        t = fine
    kernel = np.exp(-1j * np.outer(omega, t - t0_s))
    return np.asarray(kernel @ (trapezoid_weights(t) * np.asarray(x)), dtype=np.complex128)


def start_value(s: Samples) -> float:
    """The signal's start value: the mean of its samples in the first TRIM_SPAN_S."""
    head = s.t_s <= s.t_s[0] + TRIM_SPAN_S
    return float(np.mean(s.values[head]))


def end_value(s: Samples) -> float:
    """The signal at its last time, from a quadratic fit over the last TRIM_SPAN_S."""
    return end_fit(s)[0]


def end_fit(s: Samples) -> tuple[float, float]:
    """(value, rate) at the last time from a quadratic fit over the last TRIM_SPAN_S."""
    tail = s.t_s >= s.t_s[-1] - TRIM_SPAN_S
    t, x = s.t_s[tail] - s.t_s[-1], s.values[tail]
    if t.size < 4:
        return float(x[-1]), float((x[-1] - x[-2]) / (t[-1] - t[-2]))
    c = np.polyfit(t, x, 2)
    return float(c[-1]), float(c[-2])


def pitch_change(q: Samples, trim: float, t0: float, t_end: float) -> float:
    """``integral (q - trim) dt`` over ``[t0, t_end]`` (trapezoid on the raw samples)."""
    keep = (q.t_s >= t0 - 1e-9) & (q.t_s <= t_end + 1e-9)
    return float(np.trapezoid(q.values[keep] - trim, q.t_s[keep]))


def stick_activity(stick: Samples, t0: float) -> tuple[float, float]:
    """(first, last) time from t0 at which the stick is away from its start / end value."""
    x = stick.values
    peak = float(np.max(np.abs(x - start_value(stick))))
    moving_start = np.abs(x - start_value(stick)) > QUIET_FRACTION * peak
    moving_end = np.abs(x - end_value(stick)) > QUIET_FRACTION * peak
    first = stick.t_s[int(np.argmax(moving_start))] if np.any(moving_start) else stick.t_s[-1]
    last = stick.t_s[stick.t_s.size - 1 - int(np.argmax(moving_end[::-1]))] if np.any(
        moving_end) else stick.t_s[0]
    return float(first - t0), float(last - t0)


def quiet_samples(s: Samples, trim: float, t0: float, active: tuple[float, float]
                  ) -> tuple[FloatArray, FloatArray]:
    """``(t - t0, value - trim)`` of the samples outside the stick's active span ``active``."""
    t = s.t_s - t0
    keep = (t <= active[0]) | (t >= active[1])
    return np.asarray(t[keep]), np.asarray(s.values[keep] - trim)


def noise_sigma(s: Samples) -> float:
    """White-noise sigma from the spectrum above half the Nyquist frequency of the median step."""
    dt = float(np.median(np.diff(s.t_s)))
    return white_noise_sigma(s.values, dt)
