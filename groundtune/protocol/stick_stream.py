"""Ground-station excitation for real autopilots: the pitch stick as RC override or MANUAL_CONTROL.

The excitation (a :mod:`groundtune.core.excitation` signal in *pitch-command* radians, positive
nose up) is played on the vehicle's clock: :class:`StickStream` is told the vehicle time of the
newest telemetry and answers with the frame to send, at most one per ``period_s`` of vehicle time.
An optional periodic pre-roll (:func:`preroll_command`) plays the end of the period before its
start, so that the identified period is flown in steady state.

- **ArduPilot** (``kind = "rc_override"``): RC_CHANNELS_OVERRIDE on the pitch channel, sent from
  the ground-station system id (MAV_GCS_SYSID, 255): the channel value is the PWM that makes the
  FBWA pitch demand equal the command (:func:`arduplane_pwm_of_demand`, RCn_MIN/TRIM/MAX,
  RCn_REVERSED, RCn_DZ and PTCH_LIM_MAX_DEG / PTCH_LIM_MIN_DEG); the other channels are "ignore"
  (UINT16_MAX on channels 1-8, 0 on 9-18, per the MAVLink message definition). The refresh
  period must be at most a tenth of RC_OVERRIDE_TIME (0 disables overrides: refused). After the
  signal, a *release* frame (channel value 0) is sent ``release_repeats`` times.
- **PX4** (``kind = "manual_control"``): MANUAL_CONTROL in Stabilized: x = -1000 * command /
  FW_MAN_P_MAX (x positive is nose down), throttle z held at the value measured before the
  maneuver. After the signal, centred frames (x = 0) for ``release_repeats`` periods, then
  nothing (PX4 falls back to its RC).

The pitch command that the vehicle actually flew is recovered from what it reports
(:func:`arduplane_demand_of_pwm` on RC_CHANNELS, :func:`px4_demand_of_x` on its MANUAL_CONTROL
echo), never from what was sent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from groundtune.core.excitation import ExcitationSignal, sample
from groundtune.errors import ScenarioError

__all__ = ["StickFrame", "StickStream", "preroll_command", "StickKind", "RC_IGNORE_1_8",
           "RC_IGNORE_9_18",
           "RC_RELEASE_1_8", "RC_RELEASE_9_18", "override_channels", "arduplane_pwm_of_demand",
           "arduplane_demand_of_pwm", "px4_x_of_demand", "px4_demand_of_x"]

FloatArray = NDArray[np.float64]
StickKind = Literal["rc_override", "manual_control"]

RC_IGNORE_1_8 = 65535
RC_RELEASE_1_8 = 0
RC_IGNORE_9_18 = 0
RC_RELEASE_9_18 = 65534
_CHANNELS = 18


@dataclass(frozen=True)
class StickFrame:
    """One message to send: RC override channel values (18) or MANUAL_CONTROL (x, y, z, r)."""

    kind: StickKind
    values: tuple[int, ...]
    t_s: float
    command_rad: float
    release: bool = False


def override_channels(channel: int, value: int | None) -> tuple[int, ...]:
    """18 RC_CHANNELS_OVERRIDE values: ``channel`` (1-based) set to ``value`` (None: release),
    all others "ignore"."""
    if not 1 <= channel <= _CHANNELS:
        raise ScenarioError(f"RC channel {channel!r} outside 1..{_CHANNELS}")
    out = [RC_IGNORE_1_8] * 8 + [RC_IGNORE_9_18] * (_CHANNELS - 8)
    if value is None:
        out[channel - 1] = RC_RELEASE_1_8 if channel <= 8 else RC_RELEASE_9_18
    else:
        out[channel - 1] = int(value)
    return tuple(out)


def _rc(params: Mapping[str, float], ch: int, key: str) -> float:
    name = f"RC{ch}_{key}"
    if name not in params:
        raise ScenarioError(f"parameter {name} is needed for the RC override and was not read")
    return float(params[name])


def arduplane_pwm_of_demand(demand_rad: float, params: Mapping[str, float], ch: int = 2) -> int:
    """The RC pulse [us] whose FBWA pitch demand (without PTCH_TRIM_DEG) is ``demand_rad``."""
    lo, trim, hi = _rc(params, ch, "MIN"), _rc(params, ch, "TRIM"), _rc(params, ch, "MAX")
    dz = float(params.get(f"RC{ch}_DZ", 0.0))
    rev = bool(params.get(f"RC{ch}_REVERSED", 0.0))
    deg = math.degrees(demand_rad)
    up, down = float(params["PTCH_LIM_MAX_DEG"]), abs(float(params["PTCH_LIM_MIN_DEG"]))
    limit = up if deg >= 0 else down
    norm = max(-1.0, min(1.0, deg / limit)) if limit > 0 else 0.0
    if rev:
        norm = -norm
    half = hi - trim if norm >= 0 else trim - lo
    frac = dz / half if half > 0 else 0.0
    offset = 0.0 if norm == 0.0 else math.copysign(frac + abs(norm) * (1.0 - frac), norm) * half
    return int(round(max(lo, min(hi, trim + offset))))


def arduplane_demand_of_pwm(pwm: FloatArray, params: Mapping[str, float],
                            ch: int = 2) -> FloatArray:
    """FBWA pitch demand [rad] (without PTCH_TRIM_DEG) of measured RC pulses [us]."""
    lo, trim, hi = _rc(params, ch, "MIN"), _rc(params, ch, "TRIM"), _rc(params, ch, "MAX")
    dz = float(params.get(f"RC{ch}_DZ", 0.0))
    x = np.asarray(pwm, dtype=np.float64)
    half = np.where(x >= trim, hi - trim, trim - lo)
    frac = np.where(half > 0, dz / np.maximum(half, 1e-9), 0.0)
    n = np.clip((x - trim) / np.maximum(half, 1e-9), -1.0, 1.0)
    n = np.where(np.abs(n) <= frac, 0.0, np.sign(n) * (np.abs(n) - frac) / (1.0 - frac))
    if params.get(f"RC{ch}_REVERSED", 0.0):
        n = -n
    lim = np.where(n >= 0, float(params["PTCH_LIM_MAX_DEG"]),
                   abs(float(params["PTCH_LIM_MIN_DEG"])))
    return np.asarray(np.radians(n * lim), dtype=np.float64)


def px4_x_of_demand(demand_rad: float, params: Mapping[str, float]) -> int:
    """MANUAL_CONTROL.x of a Stabilized pitch demand [rad] (without FW_PSP_OFF)."""
    p_max = float(params["FW_MAN_P_MAX"])
    return int(round(max(-1000.0, min(1000.0, -1000.0 * math.degrees(demand_rad) / p_max))))


def px4_demand_of_x(x: FloatArray, params: Mapping[str, float]) -> FloatArray:
    """Stabilized pitch demand [rad] (without FW_PSP_OFF) of MANUAL_CONTROL.x values."""
    p_max = float(params["FW_MAN_P_MAX"])
    return np.asarray(np.radians(-np.asarray(x, dtype=np.float64) / 1000.0 * p_max),
                      dtype=np.float64)


def preroll_command(signal: ExcitationSignal, t_rel_s: float, preroll_s: float) -> float:
    """The command at ``t_rel_s`` from the excitation start, with a periodic pre-roll.

    A multisine of harmonics of ``1/T`` is periodic in its length ``T``: during the ``preroll_s``
    before its start the tail of the period is played (faded in by a raised cosine over the
    first half of the pre-roll), so that the identified period begins in steady state instead of
    with the loop's start-up transient. Outside ``[-preroll_s, T]``: 0.
    """
    period = float(signal.t_s[-1])
    if 0.0 <= t_rel_s <= period:
        return float(sample(signal, t_rel_s))
    if preroll_s <= 0.0 or not -preroll_s <= t_rel_s < 0.0:
        return 0.0
    into = t_rel_s + preroll_s
    fade = min(1.0, into / (0.5 * preroll_s))
    weight = 0.5 - 0.5 * math.cos(math.pi * fade)
    return weight * float(sample(signal, t_rel_s + period))


class StickStream:
    """Plays one excitation as stick frames on vehicle time (sans-I/O)."""

    def __init__(self, kind: StickKind, signal: ExcitationSignal, t0_s: float,
                 params: Mapping[str, float], *, channel: int = 2, period_s: float = 0.02,
                 throttle: int = 500, release_repeats: int = 5,
                 preroll_s: float = 0.0) -> None:
        if kind not in ("rc_override", "manual_control"):
            raise ScenarioError(f"stick stream kind {kind!r}; valid: rc_override, manual_control")
        if kind == "rc_override":
            timeout = float(params.get("RC_OVERRIDE_TIME", 3.0))
            if timeout == 0.0:
                raise ScenarioError("RC_OVERRIDE_TIME = 0 disables RC overrides on the vehicle: "
                                    "set it > 0 (ArduPilot default 3 s) or -1")
            if timeout > 0.0 and period_s > timeout / 10.0:
                raise ScenarioError(f"override refresh {period_s:g} s is not well inside "
                                    f"RC_OVERRIDE_TIME = {timeout:g} s (need <= {timeout / 10:g})")
        self.kind, self.signal, self.t0_s = kind, signal, t0_s
        self.params, self.channel, self.period_s = dict(params), channel, period_s
        self.throttle, self.release_repeats = int(throttle), release_repeats
        self.preroll_s = float(preroll_s)
        self.end_s = t0_s + float(signal.t_s[-1])
        self._last_s = -math.inf
        self._released = 0

    @property
    def finished(self) -> bool:
        """The signal is over and every release frame has been handed out."""
        return self._released >= self.release_repeats

    def frame(self, now_s: float) -> StickFrame | None:
        """The frame due at vehicle time ``now_s`` (None: nothing to send yet)."""
        if self.finished or now_s - self._last_s < self.period_s - 1e-9:
            return None
        self._last_s = now_s
        if now_s > self.end_s:
            self._released += 1
            return self._release(now_s)
        u = preroll_command(self.signal, now_s - self.t0_s, self.preroll_s)
        return StickFrame(self.kind, self._values(u), now_s, u)

    def abort(self, now_s: float) -> StickFrame:
        """The release frame, at once (abort, Ctrl-C): the stream is finished after it."""
        self._released = self.release_repeats
        return self._release(now_s)

    @staticmethod
    def release_frame(kind: StickKind, now_s: float, channel: int = 2,
                      throttle: int = 500) -> StickFrame:
        """A release frame outside any stream (e.g. on Ctrl-C after a stream ended)."""
        if kind == "rc_override":
            return StickFrame(kind, override_channels(channel, None), now_s, 0.0, True)
        return StickFrame(kind, (0, 0, int(throttle), 0), now_s, 0.0, True)

    def _values(self, u: float) -> tuple[int, ...]:
        if self.kind == "rc_override":
            return override_channels(self.channel, arduplane_pwm_of_demand(u, self.params,
                                                                           self.channel))
        return (px4_x_of_demand(u, self.params), 0, self.throttle, 0)

    def _release(self, now_s: float) -> StickFrame:
        return self.release_frame(self.kind, now_s, self.channel, self.throttle)
