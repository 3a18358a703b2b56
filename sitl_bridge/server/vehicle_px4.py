"""The surrogate speaking PX4's dialect (../shared/notes/px4-sitl.md, peers-and-protocol §6.1).

- HEARTBEAT: MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_PX4, custom_mode = main << 16 | sub << 24
  (MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7); base_mode
  CUSTOM_MODE_ENABLED + MANUAL_INPUT (+ STABILIZE in STABILIZED) + SAFETY_ARMED when armed
  (65 disarmed, 193 armed MANUAL, 209 armed STABILIZED). The arming state changes only on
  MAV_CMD_COMPONENT_ARM_DISARM.
- Parameters: PX4's names, INT32 or REAL32, BYTEWISE encoding (an INT32's bytes in the float
  field; AUTOPILOT_VERSION advertises MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, not
  C_CAST). A PARAM_SET must carry the parameter's own type; a mismatch or an unknown name is
  dropped without any reply (PX4 only logs it). Echoes carry the real index. No clamping.
- Streams at their own rates (50 Hz): ATTITUDE, HIGHRES_IMU, SCALED_IMU, SERVO_OUTPUT_RAW
  (servo2 = main output 2, the elevator), ACTUATOR_OUTPUT_STATUS (actuator[1] = that PWM),
  RC_CHANNELS (chan2 = the stick in RC2 PWM, above trim = pull), MANUAL_CONTROL (x = stick ·
  1000, forward positive), VFR_HUD. No AOA_SSA: PX4 streams no angle of attack.
- MANUAL_CONTROL x / 1000 is the pitch stick (forward = nose down), from any system.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_bridge.params import bytewise_decode, bytewise_encode, decode_param_id
from sitl_bridge.personalities.common import STICK_FULL_RAD
from sitl_bridge.server.dialects import AutopilotVehicle
from sitl_bridge.server.telemetry import STREAM_NAMES, Frame, StreamScheduler, Values
from sitl_bridge.server.vehicle import Outbox

__all__ = ["Px4Vehicle", "DEFAULT_RATES", "CAPABILITIES"]

CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
_ACTUATOR_OUTPUT_STATUS, _MANUAL_CONTROL = 375, 69
DEFAULT_RATES: dict[int, float] = {0: 1.0, 1: 1.0, 2: 1.0, 26: 50.0, 30: 50.0, 36: 50.0,
                                   65: 50.0, 69: 50.0, 74: 10.0, 105: 50.0, 375: 50.0}


class Px4Vehicle(AutopilotVehicle):
    """The PX4 dialect (module docstring)."""

    STREAMS = {**{m: STREAM_NAMES[m] for m in (0, 1, 2, 26, 30, 36, 65, 74, 105)},
               _MANUAL_CONTROL: "MANUAL_CONTROL", _ACTUATOR_OUTPUT_STATUS:
               "ACTUATOR_OUTPUT_STATUS"}
    DEFAULT_RATES = DEFAULT_RATES

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.counters.update({"param_dropped": 0})

    @classmethod
    def make_scheduler(cls, rates_hz: dict[int, float] | None, loop_rate_hz: float
                       ) -> StreamScheduler:
        return StreamScheduler(DEFAULT_RATES if rates_hz is None else rates_hz)

    # --- MAVLink output ---------------------------------------------------------------------
    def heartbeat(self) -> Any:
        ap = self.autopilot
        base = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if ap.armed else 0)
                | (mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED if ap.mode == "STABILIZED" else 0))
        status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING,
                                                 mavlink.MAV_AUTOPILOT_PX4, base,
                                                 ap.mode_number << 16, status, 3)

    def autopilot_version(self) -> Any:
        """AUTOPILOT_VERSION (MAVLink 2, bytewise parameters, COMMAND_INT)."""
        return self.mav.autopilot_version_encode(CAPABILITIES, 0x010F0000, 0, 0, 0, [0] * 8,
                                                 [0] * 8, [0] * 8, 0, 0, 1)

    def param_value(self, index: int) -> Any:
        spec, value = self.params.at(index)
        return self.mav.param_value_encode(spec.name.encode("ascii"),
                                           bytewise_encode(value, spec.ptype), int(spec.ptype),
                                           self.params.count, index)

    def encode(self, msg_id: int, sample: Any, frame: Frame) -> Values:
        us = int(round(sample.t_s * 1e6))
        if msg_id == 0:
            hb = self.heartbeat()
            return (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode, hb.system_status, 3)
        elev = self.autopilot.elevator_pwm()
        thr = int(round(1000 + 1000 * max(0.0, min(1.0, float(sample.throttle)))))
        if msg_id == 36:
            return (us & 0xFFFFFFFF, 0, 1500, elev, thr, 1500, *([0] * 12))
        if msg_id == _ACTUATOR_OUTPUT_STATUS:
            return (us, 4, [1500.0, float(elev), float(thr), 1500.0] + [0.0] * 28)
        stick = self.autopilot.stick_pitch(sample.eta_rad)
        if msg_id == 65:
            return (int(round(sample.t_s * 1000)) & 0xFFFFFFFF, 4, 1500, self.stick_pwm(stick),
                    thr, 1500, *([65535] * 14), 255)
        if msg_id == _MANUAL_CONTROL:
            return (0, int(round(stick * 1000)), 0,
                    int(round(1000 * max(0.0, min(1.0, float(sample.throttle))))), 0, 0, 0, 0,
                    0, 0, 0, 0, 0, 0, 0, 0)
        return super().encode(msg_id, sample, frame)

    def stick_pwm(self, stick: float) -> int:
        """RC2 pulse [µs] of the pitch stick (forward = below RC2_TRIM)."""
        p = self.params
        trim = p.get("RC2_TRIM")
        span = trim - p.get("RC2_MIN") if stick >= 0 else p.get("RC2_MAX") - trim
        return int(round(trim - stick * span))

    # --- input --------------------------------------------------------------------------------
    def _manual_control(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target) or msg.x == 32767:
            return
        self.counters["manual_control"] += 1
        x = max(-1000.0, min(1000.0, float(msg.x)))
        self.sim.set_pilot_stick(x / 1000.0 * STICK_FULL_RAD)

    def _set_mode_message(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if self._for_us(msg.target_system):
            self._change_mode(msg, msg.base_mode, (int(msg.custom_mode) >> 16) & 0xFF,
                              (int(msg.custom_mode) >> 24) & 0xFF, out)

    # --- parameters ---------------------------------------------------------------------------
    def _param_request_read(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        name = decode_param_id(msg.param_id)
        index = self.params.index_of(name) if msg.param_index < 0 else msg.param_index
        if 0 <= index < self.params.count:
            out[0](self.param_value(index))
        else:
            self.counters["param_dropped"] += 1

    def _param_set(self, msg: Any, channel_key: int, out: Outbox) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            self.counters["ignored_target"] += 1
            return
        name = decode_param_id(msg.param_id)
        if name not in self.params:
            self.counters["param_dropped"] += 1
            return
        ptype = self.params.spec(name).ptype
        wire_type = int(msg.param_type)
        value = (bytewise_decode(float(msg.param_value), ptype) if wire_type == int(ptype)
                 else float(msg.param_value))
        result = self.params.set(name, value, wire_type)
        if not result.accepted:
            self.counters["param_refused"] += 1
            self.counters["param_dropped"] += 1
            return
        self._push_param(name)
        out[1](self.param_value(result.index))
