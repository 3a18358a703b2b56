"""Finite Fourier transform of sampled signals on a uniform frequency grid.

The transform of a record ``x(t)`` sampled at ``t_n = n dt`` (``n = 0..N-1``, time measured from
the first sample, ``T = (N-1) dt``) is the finite integral

    X(omega) = integral_0^T x(t) exp(-j omega t) dt.

:func:`finite_fourier` evaluates it with the chirp-z transform (``scipy.signal.czt``) of the
samples and the cubic end correction of Numerical Recipes' ``dftcor`` (Morelli's ``ficor``),
rewritten for the ``exp(-j omega t)`` convention:

    X(omega) = dt [ W(theta) S(omega) + sum_j a_j(theta) x_j
                    + exp(-j omega T) sum_j conj(a_j(theta)) x_{N-1-j} ],   j = 0..3,

with ``S`` the plain sum ``sum_n x_n exp(-j omega n dt)`` and ``theta = omega dt``, which must
satisfy ``0 <= theta <= pi`` (``f <= 1/(2 dt)``, the Nyquist frequency). The frequency grid
must be uniform (chirp-z evaluates an arithmetic grid; a non-uniform grid is rejected rather than
silently rebuilt).

:class:`RecursiveFourier` accumulates the rectangle-rule sum ``dt sum_n x_n exp(-j omega t_n)``
sample by sample for live use; it equals ``finite_fourier(..., corrected=False)``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from groundtune.errors import DataError

__all__ = [
    "finite_fourier",
    "harmonic_grid",
    "uniform_grid",
    "check_grid",
    "RecursiveFourier",
    "white_noise_sigma",
    "white_noise_sigma_at",
    "NOISE_ORDERS",
    "NOISE_LEAK_LIMIT",
    "noise_order",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_GRID_RTOL = 1e-6  # relative tolerance on the spacing of a "uniform" grid
_SERIES_THETA = 0.1  # below this theta the end-correction weights use their Taylor series


def uniform_grid(f_min_hz: float, f_max_hz: float, df_hz: float) -> FloatArray:
    """Uniform grid ``f_min, f_min + df, ...`` up to ``f_max`` (inclusive within 1e-9) [Hz]."""
    if not (df_hz > 0.0 and 0.0 <= f_min_hz <= f_max_hz):
        raise DataError(
            f"need 0 <= f_min <= f_max and df > 0, got f_min={f_min_hz!r}, f_max={f_max_hz!r}, "
            f"df={df_hz!r} Hz"
        )
    n = int(np.floor((f_max_hz - f_min_hz) / df_hz + 1e-9)) + 1
    return np.asarray(f_min_hz + df_hz * np.arange(n), dtype=np.float64)


def harmonic_grid(f_min_hz: float, f_max_hz: float, duration_s: float) -> FloatArray:
    """Harmonics ``k / T`` (``k >= 1``) of the record length inside ``[f_min, f_max]`` [Hz]."""
    k_lo = max(1, int(np.ceil(f_min_hz * duration_s - 1e-9)))
    k_hi = int(np.floor(f_max_hz * duration_s + 1e-9))
    return np.arange(k_lo, k_hi + 1, dtype=np.float64) / duration_s


def check_grid(freq_hz: FloatArray, dt_s: float) -> None:
    """Raise :class:`DataError` unless ``freq_hz`` is uniform, ascending, in ``[0, 1/(2 dt)]``."""
    f = np.asarray(freq_hz, dtype=np.float64)
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)):
        raise DataError(f"frequency grid must be a non-empty finite 1-D array, got {f.shape}")
    if f[0] < 0.0:
        raise DataError(f"frequencies must be >= 0 Hz, got f_min={f[0]!r}")
    nyquist = 0.5 / dt_s
    if f[-1] > nyquist * (1.0 + 1e-12):
        raise DataError(
            f"f_max = {f[-1]:.6g} Hz is above the Nyquist frequency 1/(2 dt) = {nyquist:.6g} Hz"
        )
    if f.size > 1:
        steps = np.diff(f)
        df = (f[-1] - f[0]) / (f.size - 1)
        if df <= 0.0 or np.max(np.abs(steps - df)) > _GRID_RTOL * max(df, abs(f[-1])):
            raise DataError(
                f"frequency grid must be uniform and ascending (steps from {steps.min():.6g} "
                f"to {steps.max():.6g} Hz); chirp-z evaluates an arithmetic grid only"
            )


def finite_fourier(
    x: FloatArray, dt_s: float, freq_hz: FloatArray, *, corrected: bool = True
) -> ComplexArray:
    """Finite Fourier integral of sampled signals on a uniform frequency grid.

    Parameters
    ----------
    x : (N,) or (N, m) samples on a uniform time grid (time from the first sample), N >= 8.
    dt_s : sample interval [s].
    freq_hz : (M,) uniform ascending grid, ``0 <= f <= 1/(2 dt)`` [Hz].
    corrected : apply the cubic end correction (default). ``False`` gives the rectangle rule
        ``dt * sum_n x_n exp(-j omega n dt)``.

    Returns
    -------
    ndarray of complex
        (M,) or (M, m): ``integral_0^T x(t) exp(-j omega t) dt`` [unit of x times s].
    """
    data = np.asarray(x, dtype=np.float64)
    flat = data.ndim == 1
    cols = data[:, None] if flat else data
    if cols.ndim != 2 or cols.shape[0] < 8:
        raise DataError(f"need at least 8 samples along axis 0, got shape {data.shape}")
    f = np.asarray(freq_hz, dtype=np.float64)
    check_grid(f, dt_s)
    sums = _czt_sums(cols, dt_s, f)
    if corrected:
        sums = _end_corrected(cols, dt_s, f, sums)
    out = np.asarray(dt_s * sums, dtype=np.complex128)
    return out[:, 0] if flat else out


def _czt_sums(cols: FloatArray, dt_s: float, f: FloatArray) -> ComplexArray:
    """``sum_n x_n exp(-j omega_k n dt)`` for each column, by chirp-z."""
    w0 = 2.0 * np.pi * f[0] * dt_s
    dw = 2.0 * np.pi * (f[-1] - f[0]) / (f.size - 1) * dt_s if f.size > 1 else 0.0
    result = signal.czt(cols, m=f.size, w=np.exp(-1j * dw), a=np.exp(1j * w0), axis=0)
    return np.asarray(result, dtype=np.complex128)


def _end_corrected(
    cols: FloatArray, dt_s: float, f: FloatArray, sums: ComplexArray
) -> ComplexArray:
    """Apply the cubic (dftcor/ficor) end correction to the chirp-z sums."""
    theta = 2.0 * np.pi * f * dt_s
    weight, alphas = _correction_weights(theta)  # (M,), (M, 4)
    n = cols.shape[0]
    head = alphas @ cols[:4]  # (M, m)
    tail = np.conj(alphas) @ cols[n - 1 : n - 5 : -1]
    phase_end = np.exp(-1j * theta * (n - 1))[:, None]
    return np.asarray(weight[:, None] * sums + head + phase_end * tail, dtype=np.complex128)


def _correction_weights(theta: FloatArray) -> tuple[FloatArray, ComplexArray]:
    """W(theta) and a_0..a_3(theta) of the cubic end correction (exp(-j omega t) convention)."""
    small = theta < _SERIES_THETA
    t = np.where(small, 1.0, theta)  # avoid 0/0 in the closed forms
    weight = np.where(small, _series_w(theta), _closed_w(t))
    alphas = np.where(small[:, None], _series_alphas(theta), _closed_alphas(t))
    return np.asarray(weight, dtype=np.float64), np.asarray(alphas, dtype=np.complex128)


def _closed_w(t: FloatArray) -> FloatArray:
    t2, t4 = t * t, t**4
    return np.asarray((6.0 + t2) / (3.0 * t4) * (3.0 - 4.0 * np.cos(t) + np.cos(2.0 * t)))


def _series_w(t: FloatArray) -> FloatArray:
    return np.asarray(1.0 - 11.0 * t**4 / 720.0 + 23.0 * t**6 / 15120.0)


def _closed_alphas(t: FloatArray) -> ComplexArray:
    t2, t3, t4 = t * t, t**3, t**4
    c, s, c2, s2 = np.cos(t), np.sin(t), np.cos(2.0 * t), np.sin(2.0 * t)
    a0 = ((-42.0 + 5.0 * t2) + (6.0 + t2) * (8.0 * c - c2)) / (6.0 * t4) - 1j * (
        (-12.0 * t + 6.0 * t3) + (6.0 + t2) * s2
    ) / (6.0 * t4)
    a1 = (14.0 * (3.0 - t2) - 7.0 * (6.0 + t2) * c) / (6.0 * t4) - 1j * (
        30.0 * t - 5.0 * (6.0 + t2) * s
    ) / (6.0 * t4)
    a2 = (-4.0 * (3.0 - t2) + 2.0 * (6.0 + t2) * c) / (3.0 * t4) - 1j * (
        -12.0 * t + 2.0 * (6.0 + t2) * s
    ) / (3.0 * t4)
    a3 = (2.0 * (3.0 - t2) - (6.0 + t2) * c) / (6.0 * t4) - 1j * (6.0 * t - (6.0 + t2) * s) / (
        6.0 * t4
    )
    return np.asarray(np.stack([a0, a1, a2, a3], axis=1), dtype=np.complex128)


def _series_alphas(t: FloatArray) -> ComplexArray:
    t2, t4, t6 = t * t, t**4, t**6
    a0 = (-2.0 / 3.0 + t2 / 45.0 + 103.0 * t4 / 15120.0 - 169.0 * t6 / 226800.0) - 1j * t * (
        2.0 / 45.0 + 2.0 * t2 / 105.0 - 8.0 * t4 / 2835.0 + 86.0 * t6 / 467775.0
    )
    a1 = (7.0 / 24.0 - 7.0 * t2 / 180.0 + 5.0 * t4 / 3456.0 - 7.0 * t6 / 259200.0) - 1j * t * (
        7.0 / 72.0 - t2 / 168.0 + 11.0 * t4 / 72576.0 - 13.0 * t6 / 5987520.0
    )
    a2 = (-1.0 / 6.0 + t2 / 45.0 - 5.0 * t4 / 6048.0 + t6 / 64800.0) - 1j * t * (
        -7.0 / 90.0 + t2 / 210.0 - 11.0 * t4 / 90720.0 + 13.0 * t6 / 7484400.0
    )
    a3 = (1.0 / 24.0 - t2 / 180.0 + 5.0 * t4 / 24192.0 - t6 / 259200.0) - 1j * t * (
        7.0 / 360.0 - t2 / 840.0 + 11.0 * t4 / 362880.0 - 13.0 * t6 / 29937600.0
    )
    return np.asarray(np.stack([a0, a1, a2, a3], axis=1), dtype=np.complex128)


def white_noise_sigma(x: FloatArray, dt_s: float, f_from_hz: float | None = None) -> float:
    """Standard deviation of white measurement noise, from the spectrum above ``f_from_hz``.

    The line through the end points is removed (no end-step leakage), then
    ``sigma^2 = mean |DFT_k|^2 / N`` over the bins at or above ``f_from_hz`` (default: half the
    Nyquist frequency). Valid when the signal itself has no power there and the noise is white
    at the sample rate (not pre-filtered or interpolated); a noise-free record gives ~0.
    """
    data = np.asarray(x, dtype=np.float64)
    n = data.size
    ramp = data[0] + (data[-1] - data[0]) * np.arange(n) / (n - 1)
    spectrum = np.fft.rfft(data - ramp)
    freqs = np.fft.rfftfreq(n, dt_s)
    start = 0.25 / dt_s if f_from_hz is None else f_from_hz
    select = freqs >= start
    if not np.any(select):
        raise DataError(f"no frequency at or above {start:.6g} Hz below Nyquist {0.5 / dt_s:.6g}")
    return float(np.sqrt(np.mean(np.abs(spectrum[select]) ** 2) / n))


def white_noise_sigma_at(t_s: FloatArray, x: FloatArray, order: int = 4) -> float:
    """Standard deviation of white measurement noise from samples at their own times.

    For samples that arrived unevenly (lost packets, ArduPilot's 40 Hz in 50-Hz slots) or at a
    rate other than the record's grid: estimating on an interpolated grid would read the
    interpolation's smoothing as missing noise (0.14-0.6 of the true sigma at 20-40 Hz resampled
    to 50 Hz). Each run of ``order + 1`` consecutive samples gives the divided-difference
    combination ``sum w_i x_i`` (``w_i = 1 / prod_{j != i} (t_i - t_j)``), which cancels every
    polynomial of degree below ``order`` (the smooth response) and, for white noise, has
    variance ``sigma^2 sum w_i^2``; sigma^2 is the mean of ``(sum w_i x_i)^2 / sum w_i^2`` over
    all runs (overlapping: correlated, but every sample counts). Runs spanning more than twice
    the median span (a gap) are left out, since the response leaks into them. A signal at
    ``f`` sampled every ``h`` leaks about ``(2 pi f h)^order / sqrt(C(2 order, order))`` of its
    amplitude: 1 % of a 2-Hz signal at 20 Hz, but 30 % at 10 Hz (a link budget's streams),
    where :func:`noise_order` chooses a higher order.
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(x, dtype=np.float64)
    if t.shape != v.shape or t.ndim != 1:
        raise DataError(f"t_s and x must be 1-D of one length, got {t.shape} and {v.shape}")
    if order < 1 or t.size < 2 * (order + 1):
        raise DataError(f"noise estimate of order {order} needs at least {2 * (order + 1)} "
                        f"samples, got {t.size}")
    if np.any(np.diff(t) <= 0.0):
        raise DataError("sample times must be strictly increasing")
    index = np.arange(t.size - order)[:, None] + np.arange(order + 1)[None, :]
    tt, xx = t[index], v[index]
    diff = tt[:, :, None] - tt[:, None, :]
    eye = np.eye(order + 1, dtype=bool)
    w = 1.0 / np.prod(np.where(eye, 1.0, diff), axis=2)
    span = tt[:, -1] - tt[:, 0]
    ok = span <= 2.0 * float(np.median(span))
    ratio = (np.sum(w * xx, axis=1) ** 2 / np.sum(w * w, axis=1))[ok]
    return float(np.sqrt(np.mean(ratio)))


#: Orders :func:`noise_order` chooses from, and the largest leak of the response it accepts.
NOISE_ORDERS: tuple[int, ...] = (4, 6, 8)
NOISE_LEAK_LIMIT = 0.06


def noise_order(interval_s: float, f_top_hz: float) -> int:
    """The divided-difference order for :func:`white_noise_sigma_at` on samples every
    ``interval_s`` of a response up to ``f_top_hz``: the smallest of :data:`NOISE_ORDERS` whose
    leak ``(2 pi f h)^order / sqrt(C(2 order, order))`` is at most :data:`NOISE_LEAK_LIMIT`,
    else the largest. 20 Hz and faster with a 2-Hz band: 4 (leak 2 %); 10 Hz: 8 (5.5 %; at
    order 4 the SITL's q reads 1.45x its sigma, at 8 1.04x, six 10-Hz maneuvers pooled)."""
    x = 2.0 * math.pi * f_top_hz * interval_s
    for order in NOISE_ORDERS:
        if x**order / math.sqrt(math.comb(2 * order, order)) <= NOISE_LEAK_LIMIT:
            return order
    return NOISE_ORDERS[-1]


class RecursiveFourier:
    """Sample-by-sample Fourier sum ``dt sum_n x_n exp(-j omega t_n)`` for live use.

    Each :meth:`update` costs O(M m). The rectangle rule has no end correction; it matches
    ``finite_fourier(x, dt, f, corrected=False)`` for samples fed from ``t_0 = 0``.

    Parameters
    ----------
    freq_hz : (M,) frequencies [Hz], any order, each ``<= 1/(2 dt)``.
    dt_s : sample interval [s].
    n_signals : number of signals m transformed together.
    """

    def __init__(self, freq_hz: FloatArray, dt_s: float, n_signals: int = 1) -> None:
        f = np.asarray(freq_hz, dtype=np.float64)
        if f.ndim != 1 or f.size == 0 or np.any(f < 0.0) or np.any(f > 0.5 / dt_s):
            raise DataError(
                f"recursive transform needs frequencies in [0, {0.5 / dt_s:.6g}] Hz, got {f!r}"
            )
        self.freq_hz = f
        self.dt_s = float(dt_s)
        self._step = np.exp(-1j * 2.0 * np.pi * f * dt_s)[:, None]
        self._rotor = np.ones((f.size, 1), dtype=np.complex128)
        self._sum = np.zeros((f.size, n_signals), dtype=np.complex128)
        self.count = 0

    def update(self, x: float | FloatArray) -> None:
        """Add one sample (a scalar, or one value per signal) taken at ``t = count * dt``."""
        values = np.atleast_1d(np.asarray(x, dtype=np.float64))
        if values.shape != (self._sum.shape[1],):
            raise DataError(f"expected {self._sum.shape[1]} values per sample, got {values.shape}")
        self._sum += self._rotor * values[None, :]
        self._rotor = self._rotor * self._step
        self.count += 1

    @property
    def value(self) -> ComplexArray:
        """(M, m) current transform ``dt sum_n x_n exp(-j omega t_n)``."""
        return np.asarray(self.dt_s * self._sum, dtype=np.complex128)
