"""Frequency responses of the short-period outputs to the stick, on the raw sample times.

The outputs ``y_c`` (q [rad/s], a_z [g], and alpha [rad] when a vane exists) are referenced to
the measured stick ``eta`` [rad]: at each frequency of the grid the finite Fourier transforms

    Y_c(omega) = integral_0^T y_c(t) exp(-j omega t) dt,   U(omega) = same for eta,

give the input-referenced response ``G_c = Y_c / U``. Sensor noise and gusts uncorrelated with
the stick average out of ``Y_c / U`` instead of entering as regressors, so they do not bias it.

**Samples at their own times.** Each signal comes with its own time stamps (gaps and uneven
spacing allowed). Uniform samples: the trapezoid rule (a DFT at the chosen frequencies),
``X(omega) = sum_n w_n x_n exp(-j omega (t_n - t_0))``, ``w_n = (t_{n+1} - t_{n-1}) / 2``
(half intervals at the ends). Uneven samples: the integral of the cubic spline through them
(a quadrature rule, linear in the samples; the trapezoid rule over gaps, which interpolates
linearly, costs ~3 % on zeta at 0.04-s gaps). No resampled signal is used as data. Time is
measured from the first stick sample ``t_0``; ``T`` is the stick record's span. Each signal
has its start value (mean of the samples in its first :data:`TRIM_SPAN_S`) removed; any
remaining constant is absorbed by the transient terms of :mod:`.es_match`.

**Grid.** The excited frequencies: the multisine's harmonics when they are given
(``excited_hz``), else the record harmonics ``k / T`` inside the band (independent bins for
white noise; a sweep or a pilot's input excites them all). Frequencies must lie below the
Nyquist frequency of the median sample interval.

**The finite record.** Over a record that does not hold whole periods in steady state the ratio
is not yet the frequency response: ``Y_c = G_c U + T_c`` with the transient ``T_c`` of the
states at both ends (``C (sI - A)^-1 (x(0) - x(T) exp(-sT))``), and the slow phugoid adds its
own. :mod:`.es_match` models ``T_c`` while it fits the LOES; this module only supplies the
transforms, the naive ratio (a diagnostic) and the noise.

**Variance convention.** White sensor noise of variance ``sigma_c^2`` per sample gives the
bin noise power ``E|N_c(omega)|^2 = sigma_c^2 sum_n w_n^2`` (circular at omega != 0) and
``var(G_c) = E|N_c|^2 / |U|^2``. ``sigma_c`` comes from the signal's spectrum above half the
Nyquist frequency of its median step (:func:`groundtune.core.fourier.white_noise_sigma`:
valid for noise that is white at the sample rate); :mod:`.es_match` can use the fit residuals
instead. The Monte Carlo of ``tests/unit/test_freqresp.py`` checks the ratio's scatter.

**Closed loop.** A SAS that feeds the measured states back, ``delta = eta + sum_j c_j x_j^m``,
injects their sensor noise where the stick enters: the output noise referenced to the stick is
``N = n + G F`` with ``F = sum_j c_j n_j`` and ``G`` the closed loop per unit stick, so inside
the band it is coloured (on q 4-6x the white power below 1 Hz at the paper's gains, measured)
and correlated across the channels. The feedback is found from the data
(:func:`.loop_noise.feedback_coefficients`: the reported elevator regressed on the stick and
the measured alpha and q); ``feedback_power = sum_j c_j^2 P_j`` and ``feedback_cross_c =
c_c P_c`` for an output that is itself fed back, each ``P_j`` the white per-bin power of
sensor ``j``.
:mod:`.es_match` carries them through the matched LOES.

**Log-frequency weights.** ``log_weights`` gives each grid point its share of log-frequency
(its cell in ``ln f``, clipped to the domain the truth's equally weighted log-spaced grid
covers), so that a fit over the excited frequencies approximates the truth's fixed grid over
the band. The record-harmonic grid includes one harmonic beyond each band edge so that the
domain's ends are covered (noise-free, the edge alone moved zeta by 2 %).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy import interpolate

from groundtune.core.fourier import harmonic_grid, white_noise_sigma
from groundtune.core.loop_noise import feedback_coefficients
from groundtune.errors import DataError

__all__ = [
    "TRIM_SPAN_S",
    "OUTPUT_CHANNELS",
    "Samples",
    "FrequencyResponses",
    "nonuniform_transform",
    "trapezoid_weights",
    "log_weights",
    "truth_grid_projection",
    "excitation_grid",
    "frequency_responses",
    "pool_responses",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

TRIM_SPAN_S = 0.2  # start values are averaged over this span [s]
OUTPUT_CHANNELS: tuple[str, ...] = ("q", "az", "alpha")
TRUTH_POINTS = 40  # the truth's log-spaced grid over the band (sitl_bridge.truth)
QUIET_FRACTION = 0.01  # stick "quiet": within this fraction of its peak excursion
_MIN_POINTS = 6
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


@dataclass(frozen=True)
class FrequencyResponses:
    """Transforms of stick and outputs on the grid, the naive ratios and their noise.

    Attributes
    ----------
    freq_hz : (M,) grid [Hz].
    duration_s : T, the span of the stick record [s] (time origin: its first sample).
    on_record_harmonics : True when the grid is ``k / T`` (then ``exp(-j omega T) = 1``).
    channels : output names, a subset of :data:`OUTPUT_CHANNELS` in that order.
    input_f : (M,) stick transform U [rad s].
    output_f : (M, C) output transforms Y_c.
    response : (M, C) naive ratio Y_c / U (transient included).
    noise_power : (C,) per-bin white-noise power E|N_c|^2 of the output transforms.
    noise_sigma : (C,) the per-sample white-noise sigma it comes from.
    log_weight : (M,) share of log-frequency of each point (sums to ln(f_M / f_1)).
    v0_m_s : trim airspeed [m/s] (the a_z output equation needs it).
    start_values, end_values : (C,) each output at the record's start (0: the start value is
        the trim) and end (quadratic fit over the last :data:`TRIM_SPAN_S`), trim removed.
    stick_end : the stick at the end (same fit), trim removed [rad].
    stick_active_s : (first, last) time from ``t_0`` at which the stick leaves its start
        value and last differs from its end value (by more than :data:`QUIET_FRACTION` of
        its peak excursion): the record's quiet lead and tail lie outside [s].
    quiet : per channel, ``(t - t_0, value - trim)`` of the samples in the quiet lead and tail.
    feedback_power : per-bin power ``E|F|^2`` of the fed-back sensor noise ``F`` (module
        docstring, closed loop); 0 when no feedback was found.
    feedback_cross : (C,) ``E[N_c conj(F)]``, the output noise shared with ``F`` (a fed-back
        sensor that is also an output channel); zeros(0) means none.
    feedback : the feedback found, ``(state, coefficient)`` (:mod:`.loop_noise`).
    band_hz : the band the grid was built for (None: unknown, e.g. a hand-made record).
    q_end_rate : dq/dt at the record's end (the same fit as ``end_values``) [rad/s^2], and
    pitch_end : ``integral_0^T (q - trim) dt``, the pitch attitude change over the record [rad]
        (the phugoid's end state, :mod:`.es_transient`); None without a q channel.
    trim_values : (C,) the trim removed from each output; stick_trim : the stick's [rad].
    continues : the record starts where the previous record of a pool ends (its first sample
        is that record's last, e.g. the second window of a sign pair) and is referenced to
        that record's trim: its start state is the previous record's end state
        (:func:`.es_transient.end_transient`), not rest.
    """

    freq_hz: FloatArray
    duration_s: float
    on_record_harmonics: bool
    channels: tuple[str, ...]
    input_f: ComplexArray
    output_f: ComplexArray
    response: ComplexArray
    noise_power: FloatArray
    noise_sigma: FloatArray
    log_weight: FloatArray
    v0_m_s: float
    start_values: FloatArray
    end_values: FloatArray
    stick_end: float
    stick_active_s: tuple[float, float]
    quiet: tuple[tuple[FloatArray, FloatArray], ...]
    feedback_power: float = 0.0
    feedback_cross: FloatArray = field(default_factory=lambda: np.zeros(0))
    feedback: tuple[tuple[str, float], ...] = ()
    band_hz: tuple[float, float] | None = None
    q_end_rate: float | None = None
    pitch_end: float | None = None
    trim_values: FloatArray = field(default_factory=lambda: np.zeros(0))
    stick_trim: float = 0.0
    continues: bool = False

    @property
    def omega(self) -> FloatArray:
        """Angular frequencies [rad/s]."""
        return np.asarray(2.0 * np.pi * self.freq_hz, dtype=np.float64)

    @property
    def variance(self) -> FloatArray:
        """(M, C) variance E|G_hat - G|^2 of the ratios from the white sensor noise."""
        return np.asarray(self.noise_power[None, :] / np.abs(self.input_f[:, None]) ** 2)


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


def log_weights(freq_hz: FloatArray, band_hz: tuple[float, float] | None = None) -> FloatArray:
    """Share of log-frequency of each (ascending) grid point.

    Each point owns its cell in ``ln f`` (edges at the geometric midpoints), clipped to the
    truth's domain: :data:`TRUTH_POINTS` equally weighted log-spaced points over the band
    cover ``[ln f_min - h/2, ln f_max + h/2]``, ``h = ln(f_max / f_min) / (TRUTH_POINTS - 1)``.
    A point outside that domain gets 0. Without a band the domain is the grid's own span.
    """
    lf = np.log(np.asarray(freq_hz, dtype=np.float64))
    if lf.size < 2:
        return np.ones_like(lf)
    if band_hz is None:
        lo, hi = lf[0], lf[-1]
    else:
        h = np.log(band_hz[1] / band_hz[0]) / (TRUTH_POINTS - 1)
        lo, hi = np.log(band_hz[0]) - 0.5 * h, np.log(band_hz[1]) + 0.5 * h
    edges = np.concatenate([[-np.inf], 0.5 * (lf[1:] + lf[:-1]), [np.inf]])
    return np.asarray(np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None))


def truth_grid_projection(freq_hz: FloatArray, band_hz: tuple[float, float]) -> FloatArray:
    """(TRUTH_POINTS, M) the not-a-knot cubic spline in ``ln f`` from the grid to the truth's grid.

    ``P @ r`` is a smooth residual ``r`` given at the (ascending) grid points, interpolated to
    the truth's :data:`TRUTH_POINTS` log-spaced points over the band, each scaled by the root
    of its share of log-frequency ``h = ln(f_max / f_min) / (TRUTH_POINTS - 1)``; so
    ``|P r|^2`` approximates the truth's cost over the band from the excited frequencies. It
    is linear in ``r`` (a quadrature rule). Unlike the cells of :func:`log_weights` it does not
    give the sparse record harmonics at the band's low edge, where the LOES misfit of the
    phugoid's influence changes fastest, one cell each (noise-free, the exact response on the
    harmonics of an 11-s record moved zeta by +1.1 % at the paper gains; this rule: < 0.1 %).
    """
    lf = np.log(np.asarray(freq_hz, dtype=np.float64))
    target = np.log(np.geomspace(band_hz[0], band_hz[1], TRUTH_POINTS))
    spline = interpolate.CubicSpline(lf, np.eye(lf.size), axis=0)
    h = np.log(band_hz[1] / band_hz[0]) / (TRUTH_POINTS - 1)
    return np.asarray(np.sqrt(h) * spline(target), dtype=np.float64)


def excitation_grid(duration_s: float, band_hz: tuple[float, float],
                    excited_hz: tuple[float, ...] | None = None) -> tuple[FloatArray, bool]:
    """The grid (see the module docstring) and whether it is the record harmonics ``k / T``."""
    f_min, f_max = band_hz
    if excited_hz is not None:
        f = np.array(sorted(v for v in excited_hz if f_min - 1e-9 <= v <= f_max + 1e-9))
        on_harmonics = bool(np.allclose(f * duration_s, np.round(f * duration_s), atol=1e-6))
    else:  # the record harmonics covering the band, one beyond each edge
        f = harmonic_grid(max(f_min - 1.0 / duration_s, 1e-9), f_max + 1.0 / duration_s,
                          duration_s)
        on_harmonics = True
    if f.size < _MIN_POINTS:
        raise DataError(
            f"{f.size} excited frequencies in the band [{f_min:g}, {f_max:g}] Hz for a record of "
            f"{duration_s:.3g} s; need >= {_MIN_POINTS} (a longer record or a wider band)")
    return np.asarray(f, dtype=np.float64), on_harmonics


def _start_value(s: Samples) -> float:
    head = s.t_s <= s.t_s[0] + TRIM_SPAN_S
    return float(np.mean(s.values[head]))


def _end_value(s: Samples) -> float:
    """The signal at its last time, from a quadratic fit over the last TRIM_SPAN_S."""
    return _end_fit(s)[0]


def _end_fit(s: Samples) -> tuple[float, float]:
    """(value, rate) at the last time from a quadratic fit over the last TRIM_SPAN_S."""
    tail = s.t_s >= s.t_s[-1] - TRIM_SPAN_S
    t, x = s.t_s[tail] - s.t_s[-1], s.values[tail]
    if t.size < 4:
        return float(x[-1]), float((x[-1] - x[-2]) / (t[-1] - t[-2]))
    c = np.polyfit(t, x, 2)
    return float(c[-1]), float(c[-2])


def _pitch_change(q: Samples, trim: float, t0: float, t_end: float) -> float:
    """``integral (q - trim) dt`` over ``[t0, t_end]`` (trapezoid on the raw samples)."""
    keep = (q.t_s >= t0 - 1e-9) & (q.t_s <= t_end + 1e-9)
    return float(np.trapezoid(q.values[keep] - trim, q.t_s[keep]))


def _stick_activity(stick: Samples, t0: float) -> tuple[float, float]:
    """(first, last) time from t0 at which the stick is away from its start / end value."""
    x = stick.values
    peak = float(np.max(np.abs(x - _start_value(stick))))
    moving_start = np.abs(x - _start_value(stick)) > QUIET_FRACTION * peak
    moving_end = np.abs(x - _end_value(stick)) > QUIET_FRACTION * peak
    first = stick.t_s[int(np.argmax(moving_start))] if np.any(moving_start) else stick.t_s[-1]
    last = stick.t_s[stick.t_s.size - 1 - int(np.argmax(moving_end[::-1]))] if np.any(
        moving_end) else stick.t_s[0]
    return float(first - t0), float(last - t0)


def _quiet_samples(s: Samples, trim: float, t0: float, active: tuple[float, float]
                   ) -> tuple[FloatArray, FloatArray]:
    t = s.t_s - t0
    keep = (t <= active[0]) | (t >= active[1])
    return np.asarray(t[keep]), np.asarray(s.values[keep] - trim)


def _noise_sigma(s: Samples) -> float:
    """White-noise sigma from the spectrum above half the Nyquist frequency of the median step."""
    dt = float(np.median(np.diff(s.t_s)))
    return white_noise_sigma(s.values, dt)


def frequency_responses(
    stick: Samples,
    outputs: Mapping[str, Samples],
    band_hz: tuple[float, float],
    v0_m_s: float,
    excited_hz: tuple[float, ...] | None = None,
    grid_hz: FloatArray | None = None,
    elevator: Samples | None = None,
    fed_back: Mapping[str, Samples] | None = None,
    continues: FrequencyResponses | None = None,
) -> FrequencyResponses:
    """Transforms, naive ratios and noise of the outputs referenced to the stick.

    Parameters
    ----------
    stick : the measured stick eta [rad] at its own times.
    outputs : ``{"q": ..., "az": ..., "alpha": ...}`` (any subset with q or a_z), each at its
        own times; ``az`` in g (body z, down positive).
    band_hz : (f_min, f_max) [Hz].
    v0_m_s : trim airspeed [m/s].
    excited_hz : the excitation's frequencies (a multisine's harmonics) or None (see module).
        The Nyquist check applies to the grid's top.
    grid_hz : use exactly this grid instead (the grid of another record of a pool).
    elevator, fed_back : the reported elevator and the measured states a SAS may feed back
        (``{"alpha": ..., "q": ...}``) on the stick's times, for the closed-loop noise (module
        docstring); None: the output noise is taken as white.
    continues : the previous record of a pool when this one starts at its last sample: this
        one is then referenced to that record's trim and marked ``continues`` (its start is
        not at rest; :attr:`FrequencyResponses.continues`).

    Raises
    ------
    DataError
        Unknown channel, too few frequencies, a frequency above Nyquist, no stick power.
    """
    unknown = [c for c in outputs if c not in OUTPUT_CHANNELS]
    if unknown or not outputs:
        raise DataError(f"output channels {unknown or '(none)'}; valid: "
                        f"{', '.join(OUTPUT_CHANNELS)}")
    channels = tuple(c for c in OUTPUT_CHANNELS if c in outputs)
    t0 = float(stick.t_s[0])
    duration = float(stick.t_s[-1] - t0)
    if grid_hz is None:
        freq, on_harmonics = excitation_grid(duration, band_hz, excited_hz)
    else:
        freq = np.asarray(grid_hz, dtype=np.float64)
        on_harmonics = bool(np.allclose(freq * duration, np.round(freq * duration), atol=1e-6))
    for name, s in (("eta", stick), *outputs.items()):
        nyquist = 0.5 / float(np.median(np.diff(s.t_s)))
        if freq[-1] > nyquist:
            raise DataError(f"band top {freq[-1]:.4g} Hz is above the Nyquist frequency "
                            f"{nyquist:.4g} Hz of signal {name}")
    if continues is not None and continues.channels != channels:
        raise DataError("a continuing record needs the channels of the record it continues")
    trim = ({c: float(continues.trim_values[i]) for i, c in enumerate(channels)}
            if continues is not None else {c: _start_value(outputs[c]) for c in channels})
    stick_trim = continues.stick_trim if continues is not None else _start_value(stick)
    active = _stick_activity(stick, t0)
    u = nonuniform_transform(stick.t_s, stick.values - stick_trim, freq, t0)
    if not np.all(np.abs(u) > 0.0):
        raise DataError("the stick has no power at some excited frequency: no excitation")
    y = np.column_stack([
        nonuniform_transform(outputs[c].t_s, outputs[c].values - trim[c], freq, t0)
        for c in channels])
    sigma = np.array([_noise_sigma(outputs[c]) for c in channels])
    power = np.array([sigma[i] ** 2 * float(np.sum(trapezoid_weights(outputs[c].t_s) ** 2))
                      for i, c in enumerate(channels)])
    loop = _feedback(stick, elevator, fed_back) if elevator and fed_back else {}
    loop_power = {j: _noise_sigma(fed_back[j]) ** 2 * float(np.sum(trapezoid_weights(
        fed_back[j].t_s) ** 2)) for j in loop} if fed_back else {}
    return FrequencyResponses(
        feedback_power=float(sum(c * c * loop_power[j] for j, c in loop.items())),
        feedback_cross=np.array([loop.get(c, 0.0) * loop_power.get(c, 0.0) for c in channels]),
        feedback=tuple(loop.items()),
        freq_hz=freq, duration_s=duration, on_record_harmonics=on_harmonics, channels=channels,
        input_f=u, output_f=y, response=np.asarray(y / u[:, None], dtype=np.complex128),
        noise_power=power, noise_sigma=sigma, log_weight=log_weights(freq, band_hz),
        v0_m_s=float(v0_m_s),
        stick_active_s=active,
        quiet=tuple(_quiet_samples(outputs[c], trim[c], t0, active) for c in channels),
        start_values=(continues.end_values.copy() if continues is not None
                      else np.zeros(len(channels))),
        end_values=np.array([_end_value(outputs[c]) - trim[c] for c in channels]),
        stick_end=_end_value(stick) - stick_trim,
        trim_values=np.array([trim[c] for c in channels]), stick_trim=stick_trim,
        continues=continues is not None,
        band_hz=(float(band_hz[0]), float(band_hz[1])),
        q_end_rate=_end_fit(outputs["q"])[1] if "q" in outputs else None,
        pitch_end=(_pitch_change(outputs["q"], trim["q"], t0, t0 + duration)
                   if "q" in outputs else None))


def _feedback(stick: Samples, elevator: Samples, states: Mapping[str, Samples]
              ) -> dict[str, float]:
    """:func:`.loop_noise.feedback_coefficients` when every signal is on the stick's times."""
    t = stick.t_s
    names = [j for j in ("alpha", "q") if j in states]
    if any(s.t_s.shape != t.shape or not np.allclose(s.t_s, t)
           for s in (elevator, *(states[j] for j in names))):
        return {}
    return feedback_coefficients(stick.values, elevator.values,
                                 {j: states[j].values for j in names})


def pool_responses(records: tuple[FrequencyResponses, ...]) -> FrequencyResponses:
    """One equivalent record from several on the same grid (see :mod:`.es_match`, pooling).

    ``U_eff = sqrt(sum_k |U_k|^2)`` (real), ``Y_eff = sum_k Y_k conj(U_k) / U_eff``: the ratio
    ``Y_eff / U_eff`` is the pooled (H1) estimate ``sum_k Y_k conj(U_k) / sum_k |U_k|^2``, and
    white noise of equal power in every record keeps its power ``P`` in ``Y_eff``. For a pair
    of records whose stick inputs are equal and opposite the output's even-order (quadratic)
    part, the same in both, cancels exactly. The end values, quiet windows and activity of the
    first record are kept (the match computes each record's own transient). One record:
    returned as it is.
    """
    first = records[0]
    if len(records) == 1:
        return first
    for r in records[1:]:
        if r.channels != first.channels or not np.array_equal(r.freq_hz, first.freq_hz):
            raise DataError("pooled records need the same channels and frequency grid "
                            f"(got {r.channels} on {r.freq_hz.size} points, {first.channels} "
                            f"on {first.freq_hz.size})")
    u_eff = np.sqrt(sum(np.abs(r.input_f) ** 2 for r in records))
    y_eff = sum(r.output_f * np.conj(r.input_f)[:, None] for r in records) / u_eff[:, None]
    return replace(first, input_f=np.asarray(u_eff, dtype=np.complex128),
                   output_f=np.asarray(y_eff, dtype=np.complex128),
                   response=np.asarray(y_eff / u_eff[:, None], dtype=np.complex128),
                   noise_power=np.mean([r.noise_power for r in records], axis=0),
                   feedback_power=float(np.mean([r.feedback_power for r in records])),
                   feedback_cross=np.mean([r.feedback_cross for r in records], axis=0),
                   noise_sigma=np.sqrt(np.mean([r.noise_sigma**2 for r in records], axis=0)))
