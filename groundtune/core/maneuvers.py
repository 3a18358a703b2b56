"""Maneuver windows on vehicle time, resampled onto a uniform grid as ShortPeriodRecords.

Windows come from explicit start/end times (operator, ground excitation), from the onboard
excitation marker (``excitation_id`` non-zero while it plays) or are detected from stick activity
(a piloted maneuver, or a long recorded flight). :func:`extract` checks a window before building
the record and says why it refuses one: a signal missing from the vehicle, samples not covering
the window, information missing, or the stick or elevator sitting at its limit.

A window is judged by the information that arrived, not by the cadence it arrived at: a real
radio loses 5-20 % of packets and ArduPilot at SCHED_LOOP_RATE 50 delivers a 40-Hz stream as a
50-Hz cadence with every fifth slot empty, and neither loses what the identification needs. With
the identification band given (``WindowChecks.band_hz``) a window is accepted when, for every
signal, the longest gap between samples is small against the period of the highest identified
frequency (``max_gap_periods``) and there are enough samples per excited frequency
(``min_samples_per_frequency``, the excited frequencies being the harmonics of 1/T in the band);
only then is a gap a reason to refuse, and the reason names it and where it is. The samples that
arrived are kept at their own times (``WindowResult.samples``) for estimators that use them so;
the record for the equation-error path is resampled onto a uniform grid by linear interpolation,
so it is exactly reproducible from the same samples (live or replayed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from groundtune.core.fourier import noise_order, white_noise_sigma_at
from groundtune.core.record import SIGNAL_FIELDS, ShortPeriodRecord
from groundtune.core.signals import SignalSeries
from groundtune.errors import DataError

__all__ = [
    "GAP_TOLERANCE_S",
    "Window",
    "WindowChecks",
    "WindowResult",
    "windows_from_markers",
    "detect_stick_windows",
    "explicit_windows",
    "extract",
    "resample",
]

FloatArray = NDArray[np.float64]

# Stamps are whole milliseconds (time_boot_ms) or microseconds: an interval within a microsecond
# of the gap limit IS the limit. Without this, a 0.200-s gap at 50 Hz was refused or accepted by
# the float rounding of its end stamps (203.340 - 203.140 = 0.20000000000001705 s).
GAP_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class Window:
    """A maneuver's time span [s, vehicle time] and where it came from."""

    t0_s: float
    t1_s: float
    source: str = "explicit"  # "explicit", "excitation", "stick"
    label: str = ""

    @property
    def duration_s(self) -> float:
        return self.t1_s - self.t0_s


@dataclass(frozen=True)
class WindowChecks:
    """Acceptance limits of a window.

    band_hz : the identification band (f_min, f_max) [Hz]; when given, the gap limit is
        ``max_gap_periods`` periods of f_max and the sample count is checked per excited
        frequency. None: the fixed ``max_gap_s`` only.
    max_gap_periods : longest interval without a sample, in periods of the band's highest
        frequency (0.4 at 2 Hz: 0.2 s, ten 50-Hz slots in a row).
    min_samples_per_frequency : samples of each signal per excited frequency (harmonics of
        1/T in the band, T the window length), at least.
    max_gap_s : longest interval without a sample when no band is given [s].
    max_dropout : None (judge by information), or a largest fraction of samples missing
        against the signal's nominal (median-step) rate, for callers that want the old rule.
    max_saturated : largest fraction of time stick or elevator may sit at its limit.
    saturation_margin : a sample within this fraction of the limit counts as saturated.
    limits_rad : saturation limits by signal name (e.g. eta_rad, delta_rad) [rad].
    """

    band_hz: tuple[float, float] | None = None
    max_gap_periods: float = 0.4
    min_samples_per_frequency: float = 4.0
    max_gap_s: float = 0.12
    max_dropout: float | None = None
    max_saturated: float = 0.02
    saturation_margin: float = 0.01
    limits_rad: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.band_hz is not None and not 0.0 <= self.band_hz[0] < self.band_hz[1]:
            raise DataError(f"band_hz {self.band_hz!r}: need 0 <= f_min < f_max")
        if not self.max_gap_periods > 0.0 or not self.max_gap_s > 0.0:
            raise DataError(f"gap limits must be > 0, got max_gap_periods "
                            f"{self.max_gap_periods!r}, max_gap_s {self.max_gap_s!r}")

    def gap_limit_s(self) -> float:
        """The longest gap accepted [s]."""
        if self.band_hz is None:
            return self.max_gap_s
        return self.max_gap_periods / self.band_hz[1]

    def excited_frequencies(self, duration_s: float) -> int:
        """Harmonics of 1/T within the band (0 without a band)."""
        if self.band_hz is None or duration_s <= 0.0:
            return 0
        f_lo, f_hi = self.band_hz
        lo = max(1, math.ceil(f_lo * duration_s - 1e-9))
        return max(0, math.floor(f_hi * duration_s + 1e-9) - lo + 1)


@dataclass(frozen=True)
class WindowResult:
    """A window, its record (None when refused) and the reasons it was refused.

    samples : each signal's samples in the window, at their own times (as they arrived).
    dropout : fraction of each signal's samples missing against its nominal rate (reported).
    max_gap_s : the longest gap of any signal [s].
    """

    window: Window
    record: ShortPeriodRecord | None
    reasons: tuple[str, ...] = ()
    dropout: Mapping[str, float] = field(default_factory=dict)
    max_gap_s: float = 0.0
    samples: Mapping[str, SignalSeries] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.record is not None


def explicit_windows(spans: list[tuple[float, float]]) -> list[Window]:
    """Windows from explicit (start, end) pairs [s]; raises DataError on an empty span."""
    out = []
    for i, (t0, t1) in enumerate(spans):
        if not t1 > t0:
            raise DataError(f"window {i + 1}: end {t1!r} s must be after start {t0!r} s")
        out.append(Window(float(t0), float(t1), "explicit", f"W{i + 1}"))
    return out


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Index ranges [i, j] (inclusive) where ``mask`` is True."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def windows_from_markers(
    marker: SignalSeries, *, lead_s: float = 1.0, tail_s: float = 1.0
) -> list[Window]:
    """One window per run of a non-zero excitation marker, padded by ``lead_s`` / ``tail_s``."""
    out = []
    for i, j in _runs(marker.values != 0):
        number = int(marker.values[i])
        t1 = marker.t_s[j + 1] if j + 1 < marker.t_s.size else marker.t_s[j]
        out.append(Window(float(marker.t_s[i]) - lead_s, float(t1) + tail_s, "excitation",
                          f"EXC {number}"))
    return out


def detect_stick_windows(
    eta: SignalSeries,
    *,
    threshold_rad: float = 0.0035,
    quiet_s: float = 2.0,
    min_duration_s: float = 4.0,
    lead_s: float = 1.0,
    tail_s: float = 1.5,
) -> list[Window]:
    """Windows where the stick moves more than ``threshold_rad`` from its median (trim).

    Active stretches closer than ``quiet_s`` are merged; those shorter than ``min_duration_s``
    are dropped; each is padded by ``lead_s`` and ``tail_s`` within the data.
    """
    if len(eta) < 2:
        return []
    active = np.abs(eta.values - np.median(eta.values)) > threshold_rad
    spans: list[list[float]] = []
    for i, j in _runs(active):
        t0, t1 = float(eta.t_s[i]), float(eta.t_s[j])
        if spans and t0 - spans[-1][1] < quiet_s:
            spans[-1][1] = t1
        else:
            spans.append([t0, t1])
    lo, hi = float(eta.t_s[0]), float(eta.t_s[-1])
    out: list[Window] = []
    for t0, t1 in spans:
        if t1 - t0 >= min_duration_s:
            out.append(Window(max(lo, t0 - lead_s), min(hi, t1 + tail_s), "stick",
                              f"S{len(out) + 1}"))
    return out


def resample(series: SignalSeries, grid_s: FloatArray) -> FloatArray:
    """Linear interpolation of ``series`` at the times ``grid_s``."""
    return np.interp(grid_s, series.t_s, series.values)


def _uniform_grid(window: Window, dt_s: float) -> FloatArray:
    n = int(np.floor(window.duration_s / dt_s + 1e-9)) + 1
    return window.t0_s + dt_s * np.arange(n, dtype=np.float64)


def _coverage_reasons(name: str, s: SignalSeries, w: Window, checks: WindowChecks) -> list[str]:
    if len(s) < 2:
        return [f"{name}: {len(s)} samples in the window"]
    reasons = []
    pad = checks.gap_limit_s()
    if s.t_s[0] > w.t0_s + pad + GAP_TOLERANCE_S or s.t_s[-1] < w.t1_s - pad - GAP_TOLERANCE_S:
        reasons.append(
            f"{name}: samples cover {s.t_s[0]:.3f}..{s.t_s[-1]:.3f} s, window is "
            f"{w.t0_s:.3f}..{w.t1_s:.3f} s"
        )
    return reasons


def _longest_gap(s: SignalSeries) -> tuple[float, float]:
    """The longest interval between samples [s] and where it starts [s]."""
    steps = np.diff(s.t_s)
    k = int(np.argmax(steps))
    return float(steps[k]), float(s.t_s[k])


def _dropout(s: SignalSeries) -> float:
    """Fraction of samples missing against the signal's nominal (median-step) rate."""
    nominal = float(np.median(np.diff(s.t_s)))
    expected = (s.t_s[-1] - s.t_s[0]) / nominal + 1.0
    return max(0.0, 1.0 - s.t_s.size / float(expected))


def _saturated_fraction(values: FloatArray, limit: float, margin: float) -> float:
    return float(np.mean(np.abs(values) >= limit * (1.0 - margin)))


def _gap_reason(name: str, gap: float, at: float, checks: WindowChecks) -> str:
    limit = checks.gap_limit_s()
    if checks.band_hz is None:
        why = f"limit {limit:.3f} s"
    else:
        f_hi = checks.band_hz[1]
        why = (f"limit {limit:.3f} s: {checks.max_gap_periods:g} of the {1.0 / f_hi:.3f}-s "
               f"period of {f_hi:g} Hz, the band's highest frequency")
    return f"{name}: gap of {gap:.3f} s at {at:.3f}..{at + gap:.3f} s ({why})"


def _information_reasons(
    parts: Mapping[str, SignalSeries], window: Window, checks: WindowChecks
) -> tuple[list[str], dict[str, float], float]:
    """Gaps and missing information of each signal, the dropout fractions and the worst gap."""
    reasons: list[str] = []
    dropout: dict[str, float] = {}
    worst_gap = 0.0
    n_freq = checks.excited_frequencies(window.duration_s)
    need = int(math.ceil(checks.min_samples_per_frequency * n_freq))
    for name, s in parts.items():
        gap, at = _longest_gap(s)
        dropout[name] = _dropout(s)
        worst_gap = max(worst_gap, gap)
        if gap > checks.gap_limit_s() + GAP_TOLERANCE_S:
            reasons.append(_gap_reason(name, gap, at, checks))
        inside = int(np.count_nonzero((s.t_s >= window.t0_s) & (s.t_s <= window.t1_s)))
        if inside < need:
            reasons.append(f"{name}: {inside} samples for {n_freq} excited frequencies "
                           f"(need {checks.min_samples_per_frequency:g} per frequency, {need})")
        if checks.max_dropout is not None and dropout[name] > checks.max_dropout:
            reasons.append(f"{name}: {dropout[name]:.1%} samples missing "
                           f"(limit {checks.max_dropout:.1%})")
    return reasons, dropout, worst_gap


def _saturation_reasons(values: Mapping[str, FloatArray], checks: WindowChecks) -> list[str]:
    reasons = []
    for name, limit in checks.limits_rad.items():
        if name in values:
            frac = _saturated_fraction(values[name], limit, checks.saturation_margin)
            if frac > checks.max_saturated:
                reasons.append(f"{name}: at its limit ±{np.degrees(limit):.1f}° for {frac:.1%} "
                               f"of the window (limit {checks.max_saturated:.1%})")
    return reasons


def extract(
    window: Window,
    signals: Mapping[str, SignalSeries],
    *,
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
    checks: WindowChecks = WindowChecks(),
    missing: Mapping[str, str] | None = None,
) -> WindowResult:
    """Check ``window`` and build its :class:`ShortPeriodRecord` on a grid of step ``dt_s``.

    ``v0_m_s`` defaults to the mean of ``airspeed_m_s`` in the window. A signal absent from
    ``signals`` raises :class:`DataError` naming it (with the reason from ``missing``); data
    problems give a refused :class:`WindowResult` with its reasons.
    """
    for name in SIGNAL_FIELDS:
        if name not in signals:
            why = (missing or {}).get(name, "no such signal in the telemetry")
            raise DataError(f"signal {name} is needed for a short-period record: {why}")
    pad = checks.gap_limit_s()
    parts = {k: signals[k].between(window.t0_s - pad, window.t1_s + pad) for k in SIGNAL_FIELDS}
    reasons: list[str] = []
    for name, s in parts.items():
        reasons += _coverage_reasons(name, s, window, checks)
    if reasons:
        return WindowResult(window, None, tuple(reasons), samples=parts)
    reasons, dropout, worst_gap = _information_reasons(parts, window, checks)
    grid = _uniform_grid(window, dt_s)
    values = {name: resample(s, grid) for name, s in parts.items()}
    reasons += _saturation_reasons(values, checks)
    v0 = v0_m_s if v0_m_s is not None else _mean_airspeed(signals, window)
    if v0 is None:
        reasons.append("airspeed_m_s: no airspeed in the window and no v0_m_s given")
    if reasons or v0 is None:
        return WindowResult(window, None, tuple(reasons), dropout, worst_gap, parts)
    noise = None if _on_grid(parts, grid) else _noise_var(parts, window, dt_s, checks.band_hz)
    record = ShortPeriodRecord(t_s=grid, v0_m_s=v0, noise_var=noise, **values)
    return WindowResult(window, record, (), dropout, worst_gap, parts)


def _on_grid(parts: Mapping[str, SignalSeries], grid: FloatArray, tol_s: float = 1e-3) -> bool:
    """Every grid point of alpha, q and a_z is a sample (nothing was interpolated)."""
    for name in ("alpha_rad", "q_rad_s", "az_g"):
        t = parts[name].t_s
        k = np.clip(np.searchsorted(t, grid), 1, t.size - 1)
        nearest = np.minimum(np.abs(t[k] - grid), np.abs(t[k - 1] - grid))
        if float(nearest.max()) > tol_s:
            return False
    return True


def _noise_var(parts: Mapping[str, SignalSeries], window: Window, dt_s: float,
               band_hz: tuple[float, float] | None) -> tuple[float, float, float] | None:
    """Noise variances of alpha, q, a_z on the grid, from the samples at their own times (the
    divided-difference order for the band's top, :func:`.fourier.noise_order`; without a band,
    order 4)."""
    out = []
    for name in ("alpha_rad", "q_rad_s", "az_g"):
        s = parts[name].between(window.t0_s, window.t1_s)
        if s.t_s.size < 2:
            return None
        mean_interval = (s.t_s[-1] - s.t_s[0]) / (s.t_s.size - 1)
        order = 4 if band_hz is None else noise_order(float(mean_interval), band_hz[1])
        try:
            sigma = white_noise_sigma_at(s.t_s, s.values, order)
        except DataError:
            return None
        out.append(sigma * sigma * max(1.0, mean_interval / dt_s))
    return out[0], out[1], out[2]


def _mean_airspeed(signals: Mapping[str, SignalSeries], window: Window) -> float | None:
    s = signals.get("airspeed_m_s")
    if s is None:
        return None
    part = s.between(window.t0_s, window.t1_s)
    if len(part) == 0 or not np.all(np.isfinite(part.values)) or np.mean(part.values) <= 0:
        return None
    return float(np.mean(part.values))
