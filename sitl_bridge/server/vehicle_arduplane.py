"""The surrogate speaking ArduPlane's dialect (../shared/notes/ardupilot-sitl.md).

- HEARTBEAT: MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode = the plane mode
  number (MANUAL 0, ACRO 4, FBWA 5, ...), base_mode CUSTOM_MODE_ENABLED + SAFETY_ARMED when
  armed + MANUAL_INPUT (+ STABILIZE outside MANUAL).
- Parameters: ArduPilot's names and types, C-cast encoding, any value accepted (no clamping);
  the echo of a PARAM_SET goes to every channel with param_index 65535 and the native type;
  an unknown name or NaN/Inf gets only PARAM_ERROR.
- Streams from the main loop at SCHED_LOOP_RATE (the simulation's FCS rate): 40 Hz by default
  on a 50-Hz loop (four ticks in five); SET_MESSAGE_INTERVAL faster than 0.8 x SCHED_LOOP_RATE
  is DENIED with "Requested rate for message ID n too fast. Increase SCHED_LOOP_RATE".
- AOA_SSA is an AHRS-like estimate: the measured α, β sampled and held, refreshed at most every
  :data:`AOA_REFRESH_S` (12.5 distinct values per second on a 50-Hz loop), 0 below 2 m/s.
- RC_CHANNELS_OVERRIDE from MAV_GCS_SYSID only: chan2 65535 ignores, 0 releases, any other
  value holds the pitch stick; the override expires RC_OVERRIDE_TIME s of vehicle time after the
  last one (0 disables overrides, -1 never expires). MANUAL_CONTROL (x → pitch reversed,
  RC2_MIN + (RC2_MAX − RC2_MIN)(−x + 1000)/2000) counts as an override too.
- RC_CHANNELS.chan2 is the pitch stick in RC2 PWM; SERVO_OUTPUT_RAW.servo2 the SERVO2 pulse the
  pitch loop commands (before the servo's lag and delay).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_bridge.params import decode_param_id
from sitl_bridge.personalities.common import STICK_FULL_RAD
from sitl_bridge.server.dialects import AutopilotVehicle, LoopTickScheduler
from sitl_bridge.server.telemetry import STREAM_NAMES, Frame, StreamScheduler, Values
from sitl_bridge.server.vehicle import Outbox

__all__ = ["ArduPlaneVehicle", "AOA_REFRESH_S", "DEFAULT_RATES"]

AOA_REFRESH_S = 0.075
_STREAM_IDS = (0, 1, 2, 26, 30, 36, 65, 74, 11020)
DEFAULT_RATES: dict[int, float] = {0: 1.0, 1: 1.0, 2: 1.0, 26: 40.0, 30: 40.0, 36: 40.0,
                                   65: 40.0, 74: 10.0, 11020: 40.0}
_UNUSED = 65535


class ArduPlaneVehicle(AutopilotVehicle):
    """The ArduPlane dialect (module docstring)."""

    STREAMS = {m: STREAM_NAMES[m] for m in _STREAM_IDS}
    DEFAULT_RATES = DEFAULT_RATES
    HANDLERS = {**AutopilotVehicle.HANDLERS, "RC_CHANNELS_OVERRIDE": "_rc_override"}

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.override_pwm: int | None = None
        self._override_us = 0
        self._aoa: tuple[float, float] = (0.0, 0.0)
        self._aoa_t_s = -math.inf
        self.counters.update({"rc_override": 0, "rc_override_refused": 0})

    @classmethod
    def make_scheduler(cls, rates_hz: dict[int, float] | None, loop_rate_hz: float
                       ) -> StreamScheduler:
        return LoopTickScheduler(DEFAULT_RATES if rates_hz is None else rates_hz, loop_rate_hz)

    # --- MAVLink output ---------------------------------------------------------------------
    def heartbeat(self) -> Any:
        ap = self.autopilot
        base = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if ap.armed else 0)
                | (mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED if ap.mode != "MANUAL" else 0))
        status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING,
                                                 mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                                 ap.mode_number, status, 3)

    def encode(self, msg_id: int, sample: Any, frame: Frame) -> Values:
        if msg_id == 0:
            hb = self.heartbeat()
            return (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode, hb.system_status, 3)
        if msg_id == 11020:
            return self._aoa_ssa(sample)
        if msg_id == 65:
            return (int(round(sample.t_s * 1000)) & 0xFFFFFFFF, 4, 1500,
                    self.stick_pwm(sample.eta_rad), self._throttle_pwm(sample), 1500,
                    *([_UNUSED] * 14), 255)
        if msg_id == 36:
            return (int(round(sample.t_s * 1e6)) & 0xFFFFFFFF, 0, 1500,
                    self.autopilot.elevator_pwm(), self._throttle_pwm(sample), 1500, *([0] * 12))
        return super().encode(msg_id, sample, frame)

    def _aoa_ssa(self, sample: Any) -> Values:
        if sample.t_s - self._aoa_t_s >= AOA_REFRESH_S - 1e-9:
            slow = sample.airspeed_m_s < 2.0
            self._aoa = ((0.0, 0.0) if slow else
                         (math.degrees(sample.alpha_rad), math.degrees(sample.beta_rad)))
            self._aoa_t_s = sample.t_s
        return (int(round(sample.t_s * 1e6)), *self._aoa)

    def _throttle_pwm(self, sample: Any) -> int:
        lo, hi = self.params.get("SERVO3_MIN"), self.params.get("SERVO3_MAX")
        return int(round(lo + (hi - lo) * max(0.0, min(1.0, float(sample.throttle)))))

    # --- stick <-> RC2 PWM -------------------------------------------------------------------
    def stick_pwm(self, eta_rad: float) -> int:
        """RC2 pulse [µs] of the stick η (pull = nose up above RC2_TRIM unless reversed)."""
        p = self.params
        n = max(-1.0, min(1.0, -eta_rad / STICK_FULL_RAD))
        n = -n if p.get("RC2_REVERSED") else n
        trim = p.get("RC2_TRIM")
        span = p.get("RC2_MAX") - trim if n >= 0 else trim - p.get("RC2_MIN")
        return int(round(trim + n * span))

    def eta_of_pwm(self, pwm: float) -> float:
        """Stick η [rad] of an RC2 pulse (inverse of :meth:`stick_pwm`)."""
        p = self.params
        trim = p.get("RC2_TRIM")
        span = p.get("RC2_MAX") - trim if pwm >= trim else trim - p.get("RC2_MIN")
        n = max(-1.0, min(1.0, (pwm - trim) / span if span > 0 else 0.0))
        n = -n if p.get("RC2_REVERSED") else n
        return -n * STICK_FULL_RAD

    # --- input --------------------------------------------------------------------------------
    def _from_gcs(self, msg: Any) -> bool:
        return bool(msg.get_srcSystem() == int(self.params.get("MAV_GCS_SYSID")))

    def _hold_override(self, pwm: int) -> None:
        self.override_pwm = pwm
        self._override_us = self._clock_us()
        self.counters["rc_override"] += 1
        self.sim.set_pilot_stick(self.eta_of_pwm(pwm))

    def release_override(self) -> None:
        """Stop the pitch override: the stick goes back to centre."""
        if self.override_pwm is not None:
            self.override_pwm = None
            self.sim.set_pilot_stick(0.0)

    def _rc_override(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        if not self._from_gcs(msg) or self.params.get("RC_OVERRIDE_TIME") == 0.0:
            self.counters["rc_override_refused"] += 1
            return
        if msg.chan2_raw == 0:
            self.release_override()
        elif msg.chan2_raw != _UNUSED:
            self._hold_override(int(msg.chan2_raw))

    def _manual_control(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target) or msg.x == 32767:
            return
        if not self._from_gcs(msg) or self.params.get("RC_OVERRIDE_TIME") == 0.0:
            self.counters["rc_override_refused"] += 1
            return
        self.counters["manual_control"] += 1
        lo, hi = self.params.get("RC2_MIN"), self.params.get("RC2_MAX")
        x = max(-1000.0, min(1000.0, float(msg.x)))
        self._hold_override(int(round(lo + (hi - lo) * (-x + 1000.0) / 2000.0)))

    def poll(self, now_us: int, broadcast: Callable[[Any], None]) -> None:
        timeout = self.params.get("RC_OVERRIDE_TIME")
        if (self.override_pwm is not None and timeout > 0
                and now_us - self._override_us > timeout * 1e6):
            self.release_override()

    # --- parameters and commands ------------------------------------------------------------
    def _param_set(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters["ignored_target"] += 1
            return
        result = self.params.set(msg.param_id, float(msg.param_value), int(msg.param_type))
        if not result.accepted:
            self.counters["param_refused"] += 1
            name = decode_param_id(msg.param_id).encode("ascii", "replace")[:16]
            out[0](self.mav.param_error_encode(msg.get_srcSystem(), msg.get_srcComponent(), name,
                                               result.index, int(result.error)))
            return
        self._push_param(result.name)
        spec = self.params.spec(result.name)
        out[1](self.mav.param_value_encode(spec.name.encode("ascii"), self.params.get(spec.name),
                                           int(spec.ptype), self.params.count, 65535))

    def _cmd_set_interval(self, msg: Any, args: list[float], out: Outbox) -> None:
        interval, loop_hz = args[1], self.sim.config.fcs_rate_hz
        if 0 < interval < 1.25e6 / loop_hz:
            out[0](self.statustext(mavlink.MAV_SEVERITY_WARNING,
                                   f"Requested rate for message ID {int(args[0])} too fast. "
                                   "Increase SCHED_LOOP_RATE"))
            out[0](self._ack(msg, msg.command, mavlink.MAV_RESULT_DENIED))
            return
        super()._cmd_set_interval(msg, args, out)
