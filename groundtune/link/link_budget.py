"""Link budget: which telemetry streams an identification needs, at which rates, in how many bytes.

A radio link carries a few kB/s (a 57 600-baud SiK radio about 5 kB/s), while a vehicle's default
streams easily send 13 kB/s. :func:`plan_link` asks only for the messages that carry the signals
the identification needs (by the vehicle profile's signal map), each at the lowest rate that
serves the identification band, and turns every other stream of the profile off:

* band signals (the short-period record: alpha, q, a_z, stick, elevator; alpha only when the
  identification reads it, see :func:`unused_signals`) at the larger of
  ``oversample`` x the band's top frequency and the rate whose sample interval is the window
  check's longest accepted gap (``max_gap_periods`` periods of that frequency), rounded up to a
  rate of :data:`RATE_LADDER_HZ`;
* the excitation marker at :data:`MARKER_RATE_HZ` (window edges), airspeed at
  :data:`AIRSPEED_RATE_HZ` (its mean over the window is the trim speed).

Message sizes come from pymavlink (MAVLink 2: 10-byte header, full payload with extensions,
2-byte CRC, 13 more when signed; MAVLink 2 trims trailing zero bytes, so this is an upper bound).
A share ``reserve`` of the budget is kept for heartbeats, parameters and commands. When the plan
does not fit, :class:`~groundtune.errors.LinkBudgetError` says which budget would carry it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from groundtune.core.record import SIGNAL_FIELDS
from groundtune.errors import LinkBudgetError, ScenarioError
from groundtune.link._mav import mavlink
from groundtune.link.signal_map import VehicleProfile

__all__ = ["RATE_LADDER_HZ", "MARKER_RATE_HZ", "AIRSPEED_RATE_HZ", "StreamPlan", "LinkPlan",
           "message_bytes", "minimum_budget_bps", "needed_signals", "unused_signals",
           "band_rate_hz", "plan_link", "format_plan"]

MAVLINK2_HEADER_BYTES = 10
MAVLINK2_CRC_BYTES = 2
MAVLINK2_SIGNATURE_BYTES = 13
RATE_LADDER_HZ: tuple[float, ...] = (1.0, 2.0, 4.0, 5.0, 10.0, 20.0, 25.0, 50.0, 100.0, 200.0,
                                     400.0)
MARKER_RATE_HZ = 10.0
AIRSPEED_RATE_HZ = 2.0
DEFAULT_RESERVE = 0.10


@dataclass(frozen=True)
class StreamPlan:
    """One requested message stream."""

    message: str
    rate_hz: float
    message_bytes: int
    signals: tuple[str, ...]

    @property
    def bytes_per_s(self) -> float:
        return self.rate_hz * self.message_bytes


@dataclass(frozen=True)
class LinkPlan:
    """The streams to request, the streams to turn off, and what they cost."""

    budget_bps: float
    streams: tuple[StreamPlan, ...]
    off: tuple[str, ...]
    reserve: float
    signed: bool
    speedup: float = 1.0  # vehicle seconds per wall second (a SITL faster than real time)

    @property
    def budget_bytes_s(self) -> float:
        return self.budget_bps / 8.0

    @property
    def bytes_per_s(self) -> float:
        """Planned bytes per wall second."""
        return self.speedup * sum(s.bytes_per_s for s in self.streams)

    @property
    def share(self) -> float:
        """Fraction of the budget the planned streams take."""
        return self.bytes_per_s / self.budget_bytes_s

    def rates_hz(self) -> dict[str, float]:
        """Message -> rate for :meth:`Connection.request_streams` (0: off, interval -1)."""
        out = {s.message: s.rate_hz for s in self.streams}
        out.update({m: 0.0 for m in self.off})
        return out


def message_bytes(name: str, *, signed: bool = False) -> int:
    """Bytes on the wire of one MAVLink 2 message ``name`` (full payload, an upper bound)."""
    msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
    if msg_id is None or msg_id not in mavlink.mavlink_map:
        raise ScenarioError(f"unknown MAVLink message {name!r} (not in the ardupilotmega dialect)")
    payload = int(mavlink.mavlink_map[msg_id].unpacker.size)
    extra = MAVLINK2_SIGNATURE_BYTES if signed else 0
    return MAVLINK2_HEADER_BYTES + payload + MAVLINK2_CRC_BYTES + extra


def unused_signals(method: str, channels: Iterable[str]) -> tuple[str, ...]:
    """Record signals an identification never reads: alpha for the frequency-response method
    without an ``alpha`` channel (it matches q/eta and a_z/eta; the delay comes from eta and
    delta). The ground station neither streams nor checks them (a vehicle without a vane)."""
    if method == "frequency_response" and "alpha" not in tuple(channels):
        return ("alpha_rad",)
    return ()


def needed_signals(profile: VehicleProfile, excitation_source: str = "onboard",
                   unused: Iterable[str] = ()) -> dict[str, str]:
    """Signal -> role (``band``, ``marker`` or ``airspeed``) the identification needs.

    Every method builds the short-period record first (:data:`SIGNAL_FIELDS`), so those are
    band signals, less ``unused`` (:func:`unused_signals`); the marker only when the excitation
    is onboard and the profile has it.
    """
    skip = set(unused)
    profile.require([n for n in SIGNAL_FIELDS if n not in skip])
    roles = {name: "band" for name in SIGNAL_FIELDS if name not in skip}
    if excitation_source == "onboard" and "excitation_id" in profile.sources:
        roles["excitation_id"] = "marker"
    if "airspeed_m_s" in profile.sources:
        roles["airspeed_m_s"] = "airspeed"
    return roles


def band_rate_hz(f_max_hz: float, *, oversample: float = 5.0,
                 max_gap_periods: float = 0.4) -> float:
    """The lowest ladder rate >= ``oversample`` x ``f_max_hz`` whose interval is within the
    window check's gap limit (``max_gap_periods`` / ``f_max_hz``)."""
    if not f_max_hz > 0.0 or not oversample > 0.0 or not max_gap_periods > 0.0:
        raise ScenarioError(f"band top {f_max_hz!r} Hz, oversample {oversample!r}, gap "
                            f"{max_gap_periods!r} periods: all must be > 0")
    need = max(oversample * f_max_hz, f_max_hz / max_gap_periods)
    for rate in RATE_LADDER_HZ:
        if rate >= need - 1e-9:
            return rate
    raise LinkBudgetError(f"band top {f_max_hz:g} Hz needs {need:g} Hz streams; the highest "
                          f"rate is {RATE_LADDER_HZ[-1]:g} Hz")


def _role_rate(role: str, band_hz: float) -> float:
    return {"band": band_hz, "marker": MARKER_RATE_HZ, "airspeed": AIRSPEED_RATE_HZ}[role]


def _streams(profile: VehicleProfile, roles: Mapping[str, str], band: float,
             signed: bool) -> tuple[StreamPlan, ...]:
    rate: dict[str, float] = {}
    carried: dict[str, list[str]] = {}
    for name, role in roles.items():
        msg = profile.sources[name].message
        rate[msg] = max(rate.get(msg, 0.0), _role_rate(role, band))
        carried.setdefault(msg, []).append(name)
    return tuple(StreamPlan(m, rate[m], message_bytes(m, signed=signed), tuple(carried[m]))
                 for m in sorted(rate))


def plan_link(
    profile: VehicleProfile,
    band_hz: tuple[float, float],
    budget_bps: float,
    *,
    excitation_source: str = "onboard",
    signed: bool = False,
    oversample: float = 5.0,
    max_gap_periods: float = 0.4,
    reserve: float = DEFAULT_RESERVE,
    extra_off: Iterable[str] = (),
    speedup: float = 1.0,
    unused: Iterable[str] = (),
) -> LinkPlan:
    """The plan for ``profile`` and identification band ``band_hz`` within ``budget_bps``
    [bit/s per wall second; ``speedup`` vehicle seconds pass per wall second], without the
    record signals in ``unused`` (:func:`unused_signals`); raises :class:`LinkBudgetError`
    when it cannot fit, naming the budget that would."""
    if not math.isfinite(budget_bps) or budget_bps <= 0.0:
        raise LinkBudgetError(f"link budget {budget_bps!r} bit/s: must be a positive number")
    if not 0.0 <= reserve < 1.0:
        raise ScenarioError(f"link budget reserve {reserve!r}: must be in [0, 1)")
    band = band_rate_hz(band_hz[1], oversample=oversample, max_gap_periods=max_gap_periods)
    streams = _streams(profile, needed_signals(profile, excitation_source, unused), band, signed)
    used = {s.message for s in streams}
    off = tuple(sorted((set(profile.streams_hz) | set(extra_off)) - used))
    if not speedup > 0.0:
        raise ScenarioError(f"link budget speedup {speedup!r}: must be > 0")
    plan = LinkPlan(budget_bps, streams, off, reserve, signed, speedup)
    if plan.bytes_per_s > plan.budget_bytes_s * (1.0 - reserve):
        need_bps = minimum_budget_bps(plan)
        raise LinkBudgetError(
            f"link budget {budget_bps:g} bit/s ({plan.budget_bytes_s:.0f} B/s) cannot carry the "
            f"telemetry the identification needs: {plan.bytes_per_s:.0f} B/s "
            f"({', '.join(f'{s.message} {s.rate_hz:g} Hz' for s in streams)}) plus "
            f"{reserve:.0%} reserve{_clock(plan)}; --link-budget {need_bps} would "
            f"(or narrow the band, top {band_hz[1]:g} Hz{_slower(plan)})")
    return plan


def _clock(plan: LinkPlan) -> str:
    return f" at a {plan.speedup:g}x clock" if plan.speedup != 1.0 else ""


def _slower(plan: LinkPlan) -> str:
    """A clock speedup at which the budget carries the plan (SITL faster than real time)."""
    per_vehicle_s = plan.bytes_per_s / plan.speedup
    fits = plan.budget_bytes_s * (1.0 - plan.reserve) / per_vehicle_s
    if plan.speedup == 1.0 or fits >= plan.speedup:
        return ""
    return f", or a slower clock: --speedup {math.floor(fits * 10) / 10:g}" if fits >= 0.1 else ""


def minimum_budget_bps(plan: LinkPlan) -> int:
    """The smallest whole budget [bit/s] that carries ``plan``'s streams with its reserve."""
    return int(math.ceil(plan.bytes_per_s * 8.0 / (1.0 - plan.reserve)))


def format_plan(plan: LinkPlan) -> str:
    """The plan as lines for the progress output."""
    lines = [f"link budget {plan.budget_bps:g} bit/s ({plan.budget_bytes_s:.0f} B/s"
             f"{', signed' if plan.signed else ''}"
             f"{f', clock {plan.speedup:g}x' if plan.speedup != 1.0 else ''}): "
             f"{plan.bytes_per_s:.0f} B/s planned, "
             f"{plan.share:.0%} of the budget"]
    for s in plan.streams:
        lines.append(f"  {s.message:<18} {s.rate_hz:6g} Hz  {s.message_bytes:3d} B  "
                     f"{s.bytes_per_s * plan.speedup:7.0f} B/s  "
                     f"{s.bytes_per_s * plan.speedup / plan.budget_bytes_s:5.1%}  "
                     f"({', '.join(s.signals)})")
    if plan.off:
        lines.append(f"  off: {', '.join(plan.off)}")
    return "\n".join(lines)
