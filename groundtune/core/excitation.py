"""Pilot-stick excitation signals for short-period identification.

Four shapes, all starting at zero and returning to zero at the end of ``duration_s``:

``multisine``
    Sum of cosines at harmonics ``k/T`` of the record length ``T`` inside the band
    ``[f_min, f_max]`` (flat power), Schroeder-phased (Schroeder 1970) and then refined
    (p-norm minimisation of the waveform with p = 8 then 32, then iterative clipping, from
    Schroeder's and two seeded random starting phases; the best is kept) to lower the
    relative peak factor
    ``RPF = (max u - min u) / (2 sqrt(2) rms(u))`` (1 for a single sine). All components are
    then shifted together in time to the first zero crossing, so the signal starts at zero and,
    being periodic in ``T``, ends at zero too.
``sweep``
    Linear frequency sweep ``f_min -> f_max``, zeroed after its last zero crossing.
``3211``
    Square pulses of widths 3, 2, 1, 1 times ``t_p`` with alternating signs, then zero.
``doublet``
    One positive and one negative pulse of width ``t_p``, then zero.

With ``sign_pair_gap_s > 0`` the maneuver is a *sign pair*: the shape ``u`` on ``[0, T]``,
zero for the gap, then ``-u`` on ``[T + gap, 2 T + gap]`` (one maneuver of
``played_s = 2 T + gap``). Identified as two windows pooled (:mod:`.identify_fr`), the
airframe's even-order response, the same in both halves, cancels (issue #14).

The pulse width of the step shapes is ``t_p = 1.6 / (2 pi f_c)`` with ``f_c = sqrt(f_min f_max)``
(the usual "t_p ~ 1.6/omega" rule for a mode near the geometric band centre), shortened if
needed so the shape fits in ``duration_s``. Amplitudes are *peak* values of the stick, expressed
as the elevator command it asks for [rad].
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Literal, overload

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from groundtune.errors import ScenarioError

__all__ = [
    "ExcitationSpec",
    "ExcitationSignal",
    "SHAPE_CODES",
    "generate",
    "sample",
    "relative_peak_factor",
    "multisine_frequencies",
    "HARMONICS_CODES",
]

FloatArray = NDArray[np.float64]
Shape = Literal["multisine", "sweep", "3211", "doublet"]
Harmonics = Literal["all", "odd"]

SHAPE_CODES: dict[str, int] = {"multisine": 0, "sweep": 1, "3211": 2, "doublet": 3}
HARMONICS_CODES: dict[str, int] = {"all": 0, "odd": 1}

_CLIP_ITERATIONS = 100  # iterations of the clipping peak-factor reduction
_CLIP_LEVEL = 0.9  # clip the waveform at this fraction of its current peak each iteration
_RANDOM_STARTS = 2  # seeded random phase starts tried besides Schroeder's
_PHASE_SEED = 20240613  # fixed: generate() is deterministic


@dataclass(frozen=True)
class ExcitationSpec:
    """What to play on the stick.

    Attributes
    ----------
    shape : one of ``"multisine"``, ``"sweep"``, ``"3211"``, ``"doublet"``.
    amplitude_rad : peak stick amplitude, as elevator command [rad], > 0.
    duration_s : length of the signal [s], > 0.
    f_min_hz, f_max_hz : identification band [Hz], 0 < f_min < f_max.
    sign_pair_gap_s : 0 (default) for one signal; > 0 plays ``u``, this gap [s], then ``-u``
        (a sign pair; ``duration_s`` is then the length of each half).
    harmonics : the multisine's lines: ``"all"`` (default) every harmonic ``k/T`` in the band,
        ``"odd"`` only the odd ``k`` (an odd multisine: ``u(t + T/2) = -u(t)``, so the
        even-order response of two lines, at ``k1 +- k2``, falls on the unexcited even lines).
        Other shapes ignore it.
    preroll_s : 0 (default) or, for a multisine flown once (no sign pair), the length [s] of
        its periodic pre-roll: the period's last ``preroll_s`` played before the period, so
        that the period ``[preroll_s, preroll_s + T]`` starts near periodic steady state (the
        short period's transient from the pre-roll's start decays within about 1 s) and its
        lines are exact DFT bins of that period (``IdentifyOptions.period_s``). At most T.
    """

    shape: Shape
    amplitude_rad: float
    duration_s: float
    f_min_hz: float = 0.1
    f_max_hz: float = 2.0
    sign_pair_gap_s: float = 0.0
    harmonics: Harmonics = "all"
    preroll_s: float = 0.0

    @property
    def paired(self) -> bool:
        """True for a sign pair (``u``, gap, ``-u``)."""
        return self.sign_pair_gap_s > 0.0

    @property
    def played_s(self) -> float:
        """Length of the whole maneuver played [s]: ``T``, ``2 T + gap`` for a pair, the
        pre-roll and ``T`` for a pre-rolled multisine."""
        if self.paired:
            return 2.0 * self.duration_s + self.sign_pair_gap_s
        return self.preroll_s + self.duration_s

    def __post_init__(self) -> None:
        if self.shape not in SHAPE_CODES:
            raise ScenarioError(
                f"unknown excitation shape {self.shape!r}; valid: {', '.join(SHAPE_CODES)}"
            )
        if not (np.isfinite(self.amplitude_rad) and self.amplitude_rad > 0.0):
            raise ScenarioError(f"excitation amplitude must be > 0 rad, got {self.amplitude_rad!r}")
        if not (np.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ScenarioError(f"excitation duration must be > 0 s, got {self.duration_s!r}")
        if not (0.0 < self.f_min_hz < self.f_max_hz and np.isfinite(self.f_max_hz)):
            raise ScenarioError(
                f"excitation band must satisfy 0 < f_min < f_max, got "
                f"[{self.f_min_hz!r}, {self.f_max_hz!r}] Hz"
            )
        if not (np.isfinite(self.sign_pair_gap_s) and self.sign_pair_gap_s >= 0.0):
            raise ScenarioError(f"sign_pair_gap_s must be >= 0 s (0: no pair), got "
                                f"{self.sign_pair_gap_s!r}")
        if self.harmonics not in HARMONICS_CODES:
            raise ScenarioError(f"unknown multisine harmonics {self.harmonics!r}; valid: "
                                f"{', '.join(HARMONICS_CODES)}")
        if not (np.isfinite(self.preroll_s) and 0.0 <= self.preroll_s <= self.duration_s):
            raise ScenarioError(f"preroll_s must be in [0, duration_s = {self.duration_s:g}] s, "
                                f"got {self.preroll_s!r}")
        if self.preroll_s > 0.0 and (self.shape != "multisine" or self.paired):
            raise ScenarioError("a pre-roll (preroll_s > 0) needs a multisine flown once (shape "
                                f"multisine, no sign pair), got {self.shape!r}"
                                + (" as a sign pair" if self.paired else ""))


@dataclass(frozen=True)
class ExcitationSignal:
    """A generated excitation, sampled on ``t_s = 0, dt, ..., duration``.

    Attributes
    ----------
    t_s : (N,) time from the start of the excitation [s], spanning ``spec.played_s``.
    u_rad : (N,) stick, as elevator command [rad]; ``u_rad[0] == u_rad[-1] == 0``; for a sign
        pair the first half, zeros for the gap, then the first half negated; a pre-rolled
        multisine starts at the pre-roll's first value (not 0).
    spec : the specification it was made from.
    freqs_hz : component frequencies [Hz] for a multisine; ``[f_min, f_max]`` for a sweep;
        empty for the step shapes.
    """

    t_s: FloatArray
    u_rad: FloatArray
    spec: ExcitationSpec
    freqs_hz: FloatArray = field(default_factory=lambda: np.zeros(0))


def generate(spec: ExcitationSpec, dt_s: float) -> ExcitationSignal:
    """Generate the excitation described by ``spec`` on a uniform grid of step ``dt_s``.

    Parameters
    ----------
    spec : the excitation.
    dt_s : sample interval [s]; ``duration_s / dt_s`` is rounded to the nearest integer.

    Returns
    -------
    ExcitationSignal
        Deterministic (no randomness): the same spec and step always give the same signal.
    """
    if not (np.isfinite(dt_s) and 0.0 < dt_s <= spec.duration_s / 4.0):
        raise ScenarioError(
            f"sample interval must be in (0, duration/4] = (0, {spec.duration_s / 4:.6g}] s, "
            f"got {dt_s!r}"
        )
    n = int(round(spec.duration_s / dt_s))
    t = np.arange(n + 1, dtype=np.float64) * (spec.duration_s / n)
    freqs: FloatArray = np.zeros(0)
    if spec.shape == "multisine":
        freqs = multisine_frequencies(spec)
        u = _multisine(t, freqs, spec.duration_s)
    elif spec.shape == "sweep":
        freqs = np.array([spec.f_min_hz, min(spec.f_max_hz, 0.5 / dt_s)])
        u = _sweep(t, freqs[0], freqs[1], spec.duration_s)
    else:
        widths = (3.0, 2.0, 1.0, 1.0) if spec.shape == "3211" else (1.0, 1.0)
        u = _pulses(t, widths, _pulse_width(spec, sum(widths)))
    peak = float(np.max(np.abs(u)))
    u = u * (spec.amplitude_rad / peak)
    u[0] = 0.0
    u[-1] = 0.0
    if spec.paired:
        t, u = _sign_paired(t, u, spec.sign_pair_gap_s)
    elif spec.preroll_s > 0.0:
        t, u = _pre_rolled(t, u, spec.preroll_s)
    return ExcitationSignal(t_s=t, u_rad=u, spec=spec, freqs_hz=freqs)


def _pre_rolled(t: FloatArray, u: FloatArray, preroll_s: float) -> tuple[FloatArray, FloatArray]:
    """The period's last ``preroll_s`` (rounded to the grid), then the period, on one grid.

    ``u[-1] == u[0]`` closes the period: the pre-roll is ``u[n - m : n]``, so the played
    signal is periodic from its first sample to the period's end (its first sample is no zero:
    the stick steps onto the periodic signal)."""
    dt = float(t[1] - t[0])
    n = u.size - 1
    m = min(n, max(1, int(round(preroll_s / dt))))
    u_pre = np.concatenate([u[n - m:n], u])
    return np.arange(u_pre.size, dtype=np.float64) * dt, np.asarray(u_pre, dtype=np.float64)


def _sign_paired(t: FloatArray, u: FloatArray, gap_s: float) -> tuple[FloatArray, FloatArray]:
    """``u``, zeros for ``gap_s`` (rounded to the grid), then ``-u``, on one uniform grid."""
    dt = float(t[1] - t[0])
    n_gap = max(1, int(round(gap_s / dt)))
    # u[0] == u[-1] == 0: n_gap - 1 zeros between the halves put -u[0] at T + n_gap dt
    u_pair = np.concatenate([u, np.zeros(n_gap - 1), -u])
    t_pair = np.arange(u_pair.size, dtype=np.float64) * dt
    return t_pair, np.asarray(u_pair, dtype=np.float64)


@overload
def sample(signal: ExcitationSignal, t_s: float) -> float: ...
@overload
def sample(signal: ExcitationSignal, t_s: FloatArray) -> FloatArray: ...
def sample(signal: ExcitationSignal, t_s: float | FloatArray) -> float | FloatArray:
    """Excitation at time(s) ``t_s`` [s] from its start: linear interpolation, 0 outside.

    Parameters
    ----------
    signal : a generated excitation.
    t_s : time or array of times since the start of the excitation [s].

    Returns
    -------
    float or ndarray
        Stick [rad]; a float for a scalar time.
    """
    values = np.interp(t_s, signal.t_s, signal.u_rad, left=0.0, right=0.0)
    if np.ndim(t_s) == 0:
        return float(values)
    return np.asarray(values, dtype=np.float64)


def relative_peak_factor(u: FloatArray) -> float:
    """Relative peak factor ``(max u - min u) / (2 sqrt(2) rms(u))`` (1 for a sine)."""
    rms = float(np.sqrt(np.mean(np.square(u))))
    if rms == 0.0:
        raise ScenarioError("relative peak factor of an all-zero signal is undefined")
    return float((np.max(u) - np.min(u)) / (2.0 * np.sqrt(2.0) * rms))


def multisine_frequencies(spec: ExcitationSpec) -> FloatArray:
    """Harmonics ``k/T`` of the duration inside ``[f_min, f_max]`` [Hz] (at least one); only
    the odd ``k`` for ``spec.harmonics == "odd"``."""
    k_lo = max(1, int(np.ceil(spec.f_min_hz * spec.duration_s - 1e-9)))
    k_hi = int(np.floor(spec.f_max_hz * spec.duration_s + 1e-9))
    k = np.arange(k_lo, k_hi + 1)
    if spec.harmonics == "odd":
        k = k[k % 2 == 1]
    if k.size == 0:
        raise ScenarioError(
            f"no {'odd ' if spec.harmonics == 'odd' else ''}harmonic of 1/T = "
            f"{1 / spec.duration_s:.4g} Hz lies in the band "
            f"[{spec.f_min_hz}, {spec.f_max_hz}] Hz; lengthen duration_s or widen the band"
        )
    return np.asarray(k, dtype=np.float64) / spec.duration_s


def _schroeder_phases(n: int) -> FloatArray:
    """Schroeder (1970) phases for ``n`` equal-power components [rad]."""
    k = np.arange(1, n + 1, dtype=np.float64)
    return np.asarray(-np.pi * k * (k - 1) / n, dtype=np.float64)


def _multisine(t: FloatArray, freqs: FloatArray, period_s: float) -> FloatArray:
    """Flat-spectrum multisine with low peak factor, starting at a zero crossing."""
    phases = np.asarray(_optimised_phases(tuple(float(f) for f in freqs), period_s))
    shift = _first_zero_crossing(freqs, phases, period_s)
    omega = 2.0 * np.pi * freqs
    return np.asarray(np.cos(np.outer(t + shift, omega) + phases).sum(axis=1), dtype=np.float64)


@functools.lru_cache(maxsize=64)
def _optimised_phases(freqs: tuple[float, ...], period_s: float) -> tuple[float, ...]:
    """Phases of lowest peak factor over a few deterministic starts (Schroeder + seeded).

    Each start is refined by minimising the p-norm of the waveform (p = 8, then 32,
    a smooth stand-in for its peak) with BFGS, then by iterative clipping.
    """
    f = np.asarray(freqs)
    basis = _PeriodBasis(f, period_s)
    rng = np.random.default_rng(_PHASE_SEED)
    starts = [_schroeder_phases(f.size)]
    starts += [rng.uniform(-np.pi, np.pi, f.size) for _ in range(_RANDOM_STARTS)]
    best, best_pf = starts[0], np.inf
    for phases in starts:
        for p in (8, 32):
            phases = _pnorm_phases(basis, phases, p)
        phases = _clip_phases(basis, phases)
        pf = relative_peak_factor(basis.waveform(phases))
        if pf < best_pf:
            best, best_pf = phases, pf
    return tuple(float(x) for x in np.angle(np.exp(1j * best)))


class _PeriodBasis:
    """One period of the components, 16 points per period of the highest frequency."""

    def __init__(self, freqs: FloatArray, period_s: float) -> None:
        n_t = max(256, int(16 * freqs[-1] * period_s))
        tt = np.arange(n_t) * (period_s / n_t)
        self.arg: FloatArray = 2.0 * np.pi * np.outer(tt, freqs)

    def waveform(self, phases: FloatArray) -> FloatArray:
        return np.asarray(np.cos(self.arg + phases).sum(axis=1), dtype=np.float64)


def _pnorm_phases(basis: _PeriodBasis, phases: FloatArray, p: int) -> FloatArray:
    """Phases minimising the p-norm ``mean(u^p)^(1/p)`` of the waveform (BFGS)."""
    n_t = basis.arg.shape[0]

    def cost(ph: FloatArray) -> tuple[float, FloatArray]:
        arg = basis.arg + ph
        u = np.cos(arg).sum(axis=1)
        scale = float(np.max(np.abs(u)))
        v = u / scale
        mean_p = float(np.mean(v**p))
        value = scale * mean_p ** (1.0 / p)
        du = mean_p ** (1.0 / p - 1.0) * v ** (p - 1) / n_t
        return value, np.asarray(-(du[:, None] * np.sin(arg)).sum(axis=0), dtype=np.float64)

    result = optimize.minimize(cost, phases, jac=True, method="BFGS", options={"maxiter": 150})
    return np.asarray(result.x, dtype=np.float64)


def _clip_phases(basis: _PeriodBasis, phases: FloatArray) -> FloatArray:
    """Lower the peak factor by repeated clipping and re-projection on the flat spectrum.

    The amplitudes stay equal, only the phases change. Keeps the best phases seen.
    """
    modes = np.exp(1j * basis.arg)
    best, best_pf = phases, np.inf
    for _ in range(_CLIP_ITERATIONS):
        u = basis.waveform(phases)
        pf = relative_peak_factor(u)
        if pf < best_pf:
            best, best_pf = phases, pf
        level = _CLIP_LEVEL * float(np.max(np.abs(u)))
        # elementwise product and sum, not a BLAS matrix product (slow under thread contention)
        projection = np.sum(modes.conj() * np.clip(u, -level, level)[:, None], axis=0)
        phases = np.angle(projection)
    return np.asarray(best, dtype=np.float64)


def _first_zero_crossing(freqs: FloatArray, phases: FloatArray, period_s: float) -> float:
    """Earliest time shift in [0, T) at which the multisine crosses zero [s]."""
    n_t = max(4096, int(64 * freqs[-1] * period_s))
    tt = np.arange(n_t + 1) * (period_s / n_t)
    u = np.cos(np.outer(tt, 2.0 * np.pi * freqs) + phases).sum(axis=1)
    sign_change = np.nonzero(np.signbit(u[:-1]) != np.signbit(u[1:]))[0]
    i = int(sign_change[0])
    return float(tt[i] - u[i] * (tt[i + 1] - tt[i]) / (u[i + 1] - u[i]))


def _sweep(t: FloatArray, f0: float, f1: float, duration_s: float) -> FloatArray:
    """Linear sweep ``sin(phi(t))``, zero after its last zero crossing."""
    phase = 2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t**2 / duration_s)
    u = np.sin(phase)
    last_zero = np.floor(phase[-1] / np.pi) * np.pi
    u[phase > last_zero] = 0.0
    return np.asarray(u, dtype=np.float64)


def _pulse_width(spec: ExcitationSpec, total_units: float) -> float:
    """Pulse width t_p [s] from the band centre, shortened to fit the duration."""
    f_c = float(np.sqrt(spec.f_min_hz * spec.f_max_hz))
    return min(1.6 / (2.0 * np.pi * f_c), spec.duration_s / (total_units + 1.0))


def _pulses(t: FloatArray, widths: tuple[float, ...], t_p: float) -> FloatArray:
    """Alternating-sign pulses of the given widths (in units of ``t_p``), starting after t=0."""
    u = np.zeros_like(t)
    start = 0.0
    for i, w in enumerate(widths):
        stop = start + w * t_p
        u[(t > start) & (t <= stop)] = 1.0 if i % 2 == 0 else -1.0
        start = stop
    return u
