"""Maneuver windows on vehicle time, resampled onto a uniform grid as ShortPeriodRecords.

Windows come from explicit start/end times (operator, ground excitation), from the onboard
excitation marker (``excitation_id`` non-zero while it plays) or are detected from stick activity
(a piloted maneuver, or a long recorded flight). :func:`extract` checks a window before building
the record and says why it refuses one: a signal missing from the vehicle, samples not covering
the window, a gap longer than ``max_gap_s``, too many dropped samples, or the stick or elevator
sitting at its limit. Resampling is linear interpolation, so a record is exactly reproducible
from the same samples (live or replayed).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from groundtune.core.record import SIGNAL_FIELDS, ShortPeriodRecord
from groundtune.core.signals import SignalSeries
from groundtune.errors import DataError

__all__ = [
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

    max_gap_s : longest interval without a sample of any signal [s].
    max_dropout : largest fraction of samples missing against the signal's nominal rate.
    max_saturated : largest fraction of time stick or elevator may sit at its limit.
    saturation_margin : a sample within this fraction of the limit counts as saturated.
    limits_rad : saturation limits by signal name (e.g. eta_rad, delta_rad) [rad].
    """

    max_gap_s: float = 0.12
    max_dropout: float = 0.05
    max_saturated: float = 0.02
    saturation_margin: float = 0.01
    limits_rad: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class WindowResult:
    """A window, its record (None when refused) and the reasons it was refused."""

    window: Window
    record: ShortPeriodRecord | None
    reasons: tuple[str, ...] = ()
    dropout: Mapping[str, float] = field(default_factory=dict)
    max_gap_s: float = 0.0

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
    if s.t_s[0] > w.t0_s + checks.max_gap_s or s.t_s[-1] < w.t1_s - checks.max_gap_s:
        reasons.append(
            f"{name}: samples cover {s.t_s[0]:.3f}..{s.t_s[-1]:.3f} s, window is "
            f"{w.t0_s:.3f}..{w.t1_s:.3f} s"
        )
    return reasons


def _gap_and_dropout(s: SignalSeries) -> tuple[float, float]:
    steps = np.diff(s.t_s)
    nominal = float(np.median(steps))
    expected = (s.t_s[-1] - s.t_s[0]) / nominal + 1.0
    return float(steps.max()), max(0.0, 1.0 - s.t_s.size / expected)


def _saturated_fraction(values: FloatArray, limit: float, margin: float) -> float:
    return float(np.mean(np.abs(values) >= limit * (1.0 - margin)))


def _timing_reasons(
    parts: Mapping[str, SignalSeries], checks: WindowChecks
) -> tuple[list[str], dict[str, float], float]:
    """Gap and dropout problems of each signal, the dropout fractions and the worst gap [s]."""
    reasons: list[str] = []
    dropout: dict[str, float] = {}
    worst_gap = 0.0
    for name, s in parts.items():
        gap, dropout[name] = _gap_and_dropout(s)
        worst_gap = max(worst_gap, gap)
        if gap > checks.max_gap_s:
            reasons.append(f"{name}: gap of {gap:.3f} s (limit {checks.max_gap_s:.3f} s)")
        if dropout[name] > checks.max_dropout:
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
    pad = checks.max_gap_s
    parts = {k: signals[k].between(window.t0_s - pad, window.t1_s + pad) for k in SIGNAL_FIELDS}
    reasons: list[str] = []
    for name, s in parts.items():
        reasons += _coverage_reasons(name, s, window, checks)
    if reasons:
        return WindowResult(window, None, tuple(reasons))
    reasons, dropout, worst_gap = _timing_reasons(parts, checks)
    grid = _uniform_grid(window, dt_s)
    values = {name: resample(s, grid) for name, s in parts.items()}
    reasons += _saturation_reasons(values, checks)
    v0 = v0_m_s if v0_m_s is not None else _mean_airspeed(signals, window)
    if v0 is None:
        reasons.append("airspeed_m_s: no airspeed in the window and no v0_m_s given")
    if reasons or v0 is None:
        return WindowResult(window, None, tuple(reasons), dropout, worst_gap)
    record = ShortPeriodRecord(t_s=grid, v0_m_s=v0, **values)
    return WindowResult(window, record, (), dropout, worst_gap)


def _mean_airspeed(signals: Mapping[str, SignalSeries], window: Window) -> float | None:
    s = signals.get("airspeed_m_s")
    if s is None:
        return None
    part = s.between(window.t0_s, window.t1_s)
    if len(part) == 0 or not np.all(np.isfinite(part.values)) or np.mean(part.values) <= 0:
        return None
    return float(np.mean(part.values))
