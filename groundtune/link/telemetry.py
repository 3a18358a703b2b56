"""MAVLink messages -> named signal samples on vehicle time, by vehicle profile.

:class:`Telemetry` is fed every message (live from a connection, or from a tlog) and keeps the
raw samples of each profile signal with the vehicle time of the message (``time_boot_ms`` or
``time_usec``; messages without a time field take the latest vehicle time seen). Conversion to SI
happens when a series is asked for, with the calibration parameters known then; PARAM_VALUE
messages for those parameters update the calibration as they pass (so a tlog that recorded the
parameter read replays with the vehicle's own calibration). Samples that arrive out of order are
sorted, and of samples at one vehicle time one is kept (:meth:`Telemetry.series`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from groundtune.core.maneuvers import (
    Window,
    WindowChecks,
    WindowResult,
    detect_stick_windows,
    extract,
    windows_from_markers,
)
from groundtune.core.record import SIGNAL_FIELDS
from groundtune.core.signals import SignalSeries
from groundtune.errors import ScenarioError
from groundtune.link.signal_map import SignalSource, VehicleProfile
from groundtune.protocol.params import Encoding, decode_value

__all__ = ["Telemetry", "TelemetryStats", "find_windows", "extract_window"]

_U32_US = 2**32


@dataclass
class TelemetryStats:
    """Counts of what :class:`Telemetry` kept."""

    messages: int = 0
    samples: dict[str, int] = field(default_factory=dict)
    foreign: int = 0  # messages from another system (e.g. the ground station's own)
    untimed_dropped: int = 0  # untimed samples before any vehicle time was seen


class Telemetry:
    """Signal buffers of one vehicle.

    Parameters
    ----------
    profile : the vehicle's profile.
    params : calibration parameter values known already (others from profile defaults).
    system_id : the vehicle's MAVLink system id (default: the profile's).
    """

    def __init__(
        self,
        profile: VehicleProfile,
        params: Mapping[str, float] | None = None,
        *,
        system_id: int | None = None,
    ) -> None:
        self.profile = profile
        self.system_id = profile.system_id if system_id is None else system_id
        self.params: dict[str, float] = dict(params or {})
        self._calib = set(profile.calibration_params())
        self._by_msg: dict[str, list[tuple[str, SignalSource]]] = {}
        for name, src in profile.sources.items():
            self._by_msg.setdefault(src.message, []).append((name, src))
        self._t: dict[str, list[float]] = {n: [] for n in profile.sources}
        self._raw: dict[str, list[float]] = {n: [] for n in profile.sources}
        self._wrap: dict[str, tuple[int, int]] = {}
        self.latest_time_s: float | None = None
        self.stats = TelemetryStats()

    def feed(self, msg: Any) -> None:
        """Take one pymavlink message (anything not in the profile is ignored)."""
        kind = msg.get_type()
        if kind == "PARAM_VALUE":
            self._on_param(msg)
            return
        sources = self._by_msg.get(kind)
        if sources is None:
            return
        if msg.get_srcSystem() != self.system_id:
            self.stats.foreign += 1
            return
        self.stats.messages += 1
        for name, src in sources:
            self._take(name, src, msg)

    def _on_param(self, msg: Any) -> None:
        if msg.param_id in self._calib and msg.get_srcSystem() == self.system_id:
            enc: Encoding = "bytewise" if self.profile.param_encoding == "bytewise" else "c_cast"
            self.params[msg.param_id] = decode_value(msg.param_value, msg.param_type, enc)

    def _take(self, name: str, src: SignalSource, msg: Any) -> None:
        if any(getattr(msg, f) != v for f, v in src.match):
            return
        value = getattr(msg, src.field)
        if src.index is not None:
            value = value[src.index]
        if src.time_field:
            t = self._vehicle_time(name, src, int(getattr(msg, src.time_field)))
            if self.latest_time_s is None or t > self.latest_time_s:
                self.latest_time_s = t
        elif self.latest_time_s is None:
            self.stats.untimed_dropped += 1
            return
        else:
            t = self.latest_time_s
        self._t[name].append(t)
        self._raw[name].append(float(value))

    def _vehicle_time(self, name: str, src: SignalSource, raw: int) -> float:
        if src.time_field == "time_usec":
            last, offset = self._wrap.get(name, (raw, 0))
            if last - raw > _U32_US // 2 and last < _U32_US:
                offset += _U32_US  # uint32 µs counter (SERVO_OUTPUT_RAW) wrapped
            self._wrap[name] = (raw, offset)
            raw += offset
        return raw * src.time_scale

    # -- output --------------------------------------------------------------------------------

    def series(self, name: str) -> SignalSeries:
        """Samples of signal ``name`` in SI, sorted by vehicle time, invalid samples removed,
        one sample per vehicle time. At a time the message carries itself, the last received
        (the vehicle's newer state: the excitation marker's periodic 0 and the command's new
        number can share a millisecond, and keeping the 0 started the maneuver's window one
        marker period, 0.1 s, late); at the latest vehicle time seen (a message without a time
        field), the first (the nearest to that time)."""
        self.profile.require([name])
        t = np.asarray(self._t[name], dtype=np.float64)
        raw = np.asarray(self._raw[name], dtype=np.float64)
        order = np.argsort(t, kind="stable")  # receive order within one vehicle time
        t, raw = t[order], raw[order]
        values = self.profile.convert(name, raw, self.params)
        ok = np.isfinite(values)
        t, values = t[ok], values[ok]
        if t.size:
            later = np.diff(t) > 0.0
            own_time = bool(self.profile.sources[name].time_field)
            keep = np.concatenate((later, [True]) if own_time else ([True], later))
            t, values = t[keep], values[keep]
        return SignalSeries(t, values)

    def all_series(self) -> dict[str, SignalSeries]:
        """Every signal of the profile that has a source."""
        return {name: self.series(name) for name in self.profile.sources}

    def counts(self) -> dict[str, int]:
        return {name: len(v) for name, v in self._t.items()}

    def forget_before(self, t_s: float) -> None:
        """Drop samples older than vehicle time ``t_s`` (bounds memory in long sessions)."""
        for name in self._t:
            t = self._t[name]
            k = next((i for i, ti in enumerate(t) if ti >= t_s), len(t))
            del t[:k]
            del self._raw[name][:k]


def find_windows(
    tel: Telemetry, mode: str = "auto", *, lead_s: float = 1.0, tail_s: float = 1.5
) -> list[Window]:
    """Maneuver windows in the telemetry so far.

    ``mode``: ``"markers"`` (onboard excitation marker), ``"stick"`` (stick activity) or
    ``"auto"`` (markers when the profile has them and they show any, else stick activity).
    """
    if mode not in ("auto", "markers", "stick"):
        raise ScenarioError(f"window detection {mode!r}; valid: auto, markers, stick")
    has_markers = "excitation_id" in tel.profile.sources
    if mode == "markers" and not has_markers:
        raise ScenarioError(f"profile {tel.profile.name!r} has no excitation marker signal")
    if mode in ("auto", "markers") and has_markers:
        wins = windows_from_markers(tel.series("excitation_id"), lead_s=lead_s, tail_s=tail_s)
        if wins or mode == "markers":
            return wins
    return detect_stick_windows(tel.series("eta_rad"), lead_s=lead_s, tail_s=tail_s)


def extract_window(
    tel: Telemetry,
    window: Window,
    *,
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
    checks: WindowChecks | None = None,
    band_hz: tuple[float, float] | None = None,
    unused: Collection[str] = (),
) -> WindowResult:
    """The window's checked record (see :func:`groundtune.core.maneuvers.extract`); the
    saturation limits default to the profile's, and with ``band_hz`` (the identification band)
    the window is judged by the information that arrived for that band. Record signals in
    ``unused`` (the identification never reads them, :func:`groundtune.link.link_budget.
    unused_signals`) are neither needed nor checked: the record holds zeros for them, at the
    times of ``q_rad_s``. Raises DataError if the profile lacks a signal the record needs,
    naming it."""
    prof = tel.profile
    prof.require([n for n in SIGNAL_FIELDS if n not in unused])
    chk = checks if checks is not None else WindowChecks(limits_rad=prof.limits_rad,
                                                         band_hz=band_hz)
    signals = {name: tel.series(name) for name in prof.sources if name not in unused}
    for name in unused:
        q = signals["q_rad_s"]
        signals[name] = SignalSeries(q.t_s, np.zeros_like(q.values))
    res = extract(window, signals, dt_s=dt_s, v0_m_s=v0_m_s, checks=chk, missing=prof.missing)
    if unused and res.reasons:  # the stand-ins follow q: their reasons repeat q's
        kept = tuple(r for r in res.reasons if r.split(":", 1)[0] not in unused)
        res = dataclasses.replace(res, reasons=kept)
    return res
