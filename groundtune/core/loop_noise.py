"""The sensor noise a stability augmentation feeds back, found from the reported elevator.

A SAS that feeds the measured states back, ``delta = eta + sum_j c_j x_j^m``, injects their
sensor noise where the stick enters, so the outputs' noise referenced to the stick is
``N = n + G F``, ``F = sum_j c_j n_j`` (:mod:`.freqresp`, :mod:`.es_match`).
:func:`feedback_coefficients` finds the ``c_j`` from the data; :func:`closed_loop_noise` gives
the outputs' per-bin noise cross-power through a closed loop ``G``.
:func:`local_residual_cross` gives it from the fit's residuals instead, bin by bin: what the
outputs hold that the stick does not explain, gusts included (in turbulence the gust response
is most of it, and it is coloured and shared by q and a_z, which sensor noise is not).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

__all__ = ["feedback_coefficients", "closed_loop_noise", "local_residual_cross", "LOCAL_HALF_WIDTH"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

LOCAL_HALF_WIDTH = 3  # bins each side averaged by local_residual_cross (7 bins: 0.7 Hz at T = 10 s)
_FEEDBACK_LAGS = 6  # FIR taps per signal in the regression of the elevator (0.12 s at 50 Hz)
_FEEDBACK_MIN_FIT = 0.98  # R^2 below this: the elevator is not explained, no feedback model
_FEEDBACK_COHERENCE = 0.5  # the states' noise must explain this much of the elevator's above
# half Nyquist, or the measured states (their noise with them) are not what is fed back


def feedback_coefficients(stick: FloatArray, elevator: FloatArray,
                          states: Mapping[str, FloatArray]) -> dict[str, float]:
    """``{state: c_j}`` of ``delta = b eta + sum_j c_j x_j^m`` (relative to the stick's ``b``).

    Linear regression of the reported elevator on :data:`_FEEDBACK_LAGS` lagged samples each of
    the stick and of the measured states (a short FIR absorbs the transport delay and the
    actuator), each coefficient the sum of its taps over the stick's. The loop feeds the
    *measured* states, their sensor noise with them, only if that noise is in the elevator:
    above half the Nyquist frequency (no signal there, only noise) the states explain at least
    :data:`_FEEDBACK_COHERENCE` of the elevator's power. Otherwise (no feedback, an elevator
    formed from clean or filtered states or with its own measurement noise, one the regression
    explains less than :data:`_FEEDBACK_MIN_FIT` of) the result is empty. All signals are on
    the same uniform sample times.
    """
    names = [j for j in ("alpha", "q") if j in states]
    if not names:
        return {}
    lags = _FEEDBACK_LAGS
    signals = [np.asarray(stick, dtype=np.float64), *(np.asarray(states[j], dtype=np.float64)
                                                        for j in names)]
    cols = [np.column_stack([x[lags - k: x.size - k] - x[0] for k in range(lags)]) for x in signals]
    x = np.column_stack([*cols, np.ones(signals[0].size - lags)])
    y = np.asarray(elevator[lags:] - elevator[0], dtype=np.float64)
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    stick_gain = float(np.sum(coef[:lags]))
    spread = float(np.sum((y - np.mean(y)) ** 2))
    fit = 1.0 - float(np.sum((y - x @ coef) ** 2)) / spread if spread > 0.0 else 0.0
    if fit < _FEEDBACK_MIN_FIT or abs(stick_gain) < 0.1:
        return {}
    found = {j: float(np.sum(coef[(i + 1) * lags: (i + 2) * lags])) / stick_gain
             for i, j in enumerate(names)}
    fed = _noise_fed_back(np.asarray(elevator, dtype=np.float64), signals[1:])
    return found if fed >= _FEEDBACK_COHERENCE else {}


def _noise_fed_back(elevator: FloatArray, states: list[FloatArray]) -> float:
    """Fraction of the elevator's power above half the Nyquist frequency that the states'
    power there explains (multiple coherence, complex coefficients per quarter of that band
    so that an actuator's lag and delay are absorbed): ~1 when their sensor noise is fed back,
    ~0 for an elevator of clean or filtered states or one with its own measurement noise."""
    n = elevator.size
    ramp = np.arange(n) / (n - 1)

    def spectrum(x: FloatArray) -> ComplexArray:
        return np.asarray(np.fft.rfft(x - x[0] - (x[-1] - x[0]) * ramp), dtype=np.complex128)

    d = spectrum(elevator)
    xs = np.column_stack([spectrum(x) for x in states])
    high = np.arange(d.size)[np.arange(d.size) >= d.size // 2]
    explained = 0.0
    for part in np.array_split(high, 4):
        coef, *_ = np.linalg.lstsq(xs[part], d[part], rcond=None)
        explained += float(np.sum(np.abs(xs[part] @ coef) ** 2))
    total = float(np.sum(np.abs(d[high]) ** 2))
    return explained / total if total > 0.0 else 0.0


def closed_loop_noise(white_power: FloatArray, feedback_power: float, feedback_cross: FloatArray,
                      loop: ComplexArray) -> ComplexArray:
    """(M, C, C) ``E[N_c conj(N_d)]`` of ``N = n + G F`` per bin.

    ``white_power`` (C,) the outputs' white noise power ``E|n_c|^2``, ``feedback_power``
    ``E|F|^2``, ``feedback_cross`` (C,) ``E[n_c conj(F)]`` (real), ``loop`` (M, C) ``G``.
    """
    g = np.asarray(loop, dtype=np.complex128)
    x = np.asarray(feedback_cross, dtype=np.float64)
    out = (np.diag(np.asarray(white_power, dtype=np.float64))[None, :, :]
           + g[:, :, None] * x[None, None, :] + x[None, :, None] * np.conj(g)[:, None, :]
           + feedback_power * g[:, :, None] * np.conj(g)[:, None, :])
    return np.asarray(out, dtype=np.complex128)


def local_residual_cross(residuals: ComplexArray, fitted: float,
                         half_width: int = LOCAL_HALF_WIDTH) -> ComplexArray:
    """(M, C, C) ``E[N_c conj(N_d)]`` per bin from the residuals ``r`` (M, C) of the outputs.

    The residual outer products ``r_k r_k^H`` averaged over the bins within ``half_width`` of
    each bin (fewer at the grid's ends): a per-bin, cross-channel estimate of the output noise
    that follows a coloured spectrum (the gust response peaks near the short period) and keeps
    the channels' correlation (a vertical gust moves q and a_z together). Scaled by
    ``2 M C / (2 M C - fitted)`` for the ``fitted`` real parameters the residuals lost. A bin's
    complex noise of power ``P`` (real and imaginary parts ``P / 2`` each) gives ``P`` on the
    diagonal.
    """
    r = np.asarray(residuals, dtype=np.complex128)
    if r.ndim != 2 or r.shape[0] < 1 or half_width < 0:
        raise ValueError(f"residuals must be (M, C) with M >= 1 and half_width >= 0, "
                         f"got {r.shape}, {half_width}")
    m, c = r.shape
    real_dof = 2.0 * m * c
    scale = real_dof / max(real_dof - fitted, 1.0)
    outer = r[:, :, None] * np.conj(r)[:, None, :]  # (M, C, C)
    total = np.concatenate([np.zeros((1, c, c), dtype=np.complex128), np.cumsum(outer, axis=0)])
    k = np.arange(m)
    lo, hi = np.maximum(k - half_width, 0), np.minimum(k + half_width + 1, m)
    local = (total[hi] - total[lo]) / (hi - lo)[:, None, None]
    return np.asarray(scale * local, dtype=np.complex128)
