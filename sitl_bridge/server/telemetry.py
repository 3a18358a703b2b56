"""Telemetry streams of the SITL: the stream table, a vehicle-time scheduler, and the encoders.

Default rates (vehicle time, settable with MAV_CMD_SET_MESSAGE_INTERVAL):

=================  ======  =======  ===========================================================
message            id      rate Hz  content
=================  ======  =======  ===========================================================
HEARTBEAT          0       1        MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_GENERIC, armed, ACTIVE
SYS_STATUS         1       1        errors_comm = unparsable frames, errors_count1 = signing
                                    rejects, errors_count2 = refused PARAM_SETs,
                                    errors_count3 = outgoing messages dropped
SYSTEM_TIME        2       1        time_unix_usec = boot wall time + vehicle time
SCALED_IMU         26      50       accelerations mG, rates mrad/s (body)
ATTITUDE           30      50       roll/pitch/yaw rad, p/q/r rad/s
SERVO_OUTPUT_RAW   36      50       servo2 = elevator PWM (see mapping), servo3 throttle
RC_CHANNELS        65      50       chan2 = pitch stick PWM (see mapping), chan3 throttle
VFR_HUD            74      10       airspeed, heading, throttle %, altitude, climb
HIGHRES_IMU        105     50       accelerations m/s², rates rad/s, pressures hPa
NAMED_VALUE_INT    252     10       "EXC_ID": maneuver number while it plays, 0 when idle
AOA_SSA            11020   50       AOA, SSA deg
=================  ======  =======  ===========================================================

Sensor messages carry the vehicle time at which the sample was taken (time_boot_ms rounded to
the millisecond, time_usec to the microsecond; SERVO_OUTPUT_RAW.time_usec is uint32 and wraps
every 71.6 min); the others the vehicle time at which they are sent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_bridge.params import ParamServer
from sitl_bridge.server.mapping import servo_pwm, stick_pwm

__all__ = ["STREAM_NAMES", "DEFAULT_RATES_HZ", "MAX_RATE_HZ", "StreamScheduler", "Frame",
           "encode_stream", "stream_message", "heartbeat", "Values"]

G0 = 9.80665
MAX_RATE_HZ = 400.0
UINT16_UNUSED = 65535

#: Streamable messages by id.
STREAM_NAMES: dict[int, str] = {
    0: "HEARTBEAT", 1: "SYS_STATUS", 2: "SYSTEM_TIME", 26: "SCALED_IMU", 30: "ATTITUDE",
    36: "SERVO_OUTPUT_RAW", 65: "RC_CHANNELS", 74: "VFR_HUD", 105: "HIGHRES_IMU",
    252: "NAMED_VALUE_INT", 11020: "AOA_SSA",
}
#: Default rates [Hz of vehicle time].
DEFAULT_RATES_HZ: dict[int, float] = {
    0: 1.0, 1: 1.0, 2: 1.0, 26: 50.0, 30: 50.0, 36: 50.0, 65: 50.0, 74: 10.0, 105: 50.0,
    252: 10.0, 11020: 50.0,
}


def _interval_us(rate_hz: float) -> int:
    return 0 if rate_hz <= 0 else int(round(1e6 / rate_hz))


class StreamScheduler:
    """When each stream is due, in integer microseconds of vehicle time.

    Streams at interval ``T`` are sent at the multiples of ``T`` (so 50 Hz streams coincide with
    the 50 Hz sensor samples).
    """

    def __init__(self, rates_hz: dict[int, float] | None = None) -> None:
        rates = DEFAULT_RATES_HZ if rates_hz is None else rates_hz
        self._interval: dict[int, int] = {m: _interval_us(r) for m, r in rates.items()}
        self._next: dict[int, int] = {m: 0 for m in self._interval}

    def interval_us(self, msg_id: int) -> int:
        """Current interval [µs]; 0 when disabled; KeyError when not streamable."""
        return self._interval[msg_id]

    def set_interval(self, msg_id: int, interval_us: int, now_us: int) -> None:
        """Set a stream's interval: -1 disables, 0 restores the default (µs of vehicle time)."""
        if msg_id not in self._interval:
            raise KeyError(msg_id)
        if interval_us == 0:
            interval_us = _interval_us(DEFAULT_RATES_HZ[msg_id])
        self._interval[msg_id] = max(0, interval_us)
        if interval_us > 0:
            self._next[msg_id] = -(-now_us // interval_us) * interval_us

    def next_due_us(self) -> int:
        """Earliest due time of all enabled streams (a large number if none)."""
        due = [self._next[m] for m, i in self._interval.items() if i > 0]
        return min(due) if due else 1 << 62

    def pop_due(self, now_us: int) -> list[int]:
        """Streams due at or before ``now_us``, rescheduled to their next multiple."""
        out = []
        for msg_id, interval in self._interval.items():
            if interval > 0 and self._next[msg_id] <= now_us:
                out.append(msg_id)
                self._next[msg_id] = (now_us // interval + 1) * interval
        return out


@dataclass(frozen=True)
class Frame:
    """What the encoders need besides the sensor sample."""

    now_s: float
    params: ParamServer
    exc_id: int
    boot_unix_s: float
    counters: dict[str, int]
    load_permille: int


def _ms(t_s: float) -> int:
    return int(round(t_s * 1000.0)) & 0xFFFFFFFF


def _us(t_s: float) -> int:
    return int(round(t_s * 1e6))


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(x))))


def _isa(alt_m: float) -> tuple[float, float]:
    """ISA (pressure [Pa], density [kg/m³]) below 11 km."""
    theta = 1.0 - 2.25577e-5 * alt_m
    return 101325.0 * theta**5.25588, 1.225 * theta**4.25588


_MODE = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
         | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED)
_HEARTBEAT = (mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_GENERIC, _MODE, 0,
              mavlink.MAV_STATE_ACTIVE, 3)
_SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
            | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION)
_HIGHRES_FIELDS = 0x3F | (1 << 9) | (1 << 10) | (1 << 11)

#: Field values of a message in pymavlink's ``fieldnames`` order (extensions included).
Values = tuple[Any, ...]


def heartbeat(mav: mavlink.MAVLink) -> mavlink.MAVLink_message:
    """HEARTBEAT of a flying fixed-wing vehicle (armed, manual input, stabilised)."""
    return mavlink.MAVLink_heartbeat_message(*_HEARTBEAT)


def _attitude(s: Any, f: Frame) -> Values:
    return (_ms(s.t_s), s.roll_rad, s.pitch_rad, s.yaw_rad, s.p_rad_s, s.q_rad_s, s.r_rad_s)


def _highres_imu(s: Any, f: Frame) -> Values:
    p_pa, rho = _isa(s.altitude_m)
    qbar_hpa = 0.5 * rho * s.airspeed_m_s**2 / 100.0
    return (_us(s.t_s), s.ax_g * G0, s.ay_g * G0, s.az_g * G0, s.p_rad_s, s.q_rad_s, s.r_rad_s,
            0.0, 0.0, 0.0, p_pa / 100.0, qbar_hpa, s.altitude_m, 15.0, _HIGHRES_FIELDS, 0)


def _scaled_imu(s: Any, f: Frame) -> Values:
    return (_ms(s.t_s), _i16(s.ax_g * 1000), _i16(s.ay_g * 1000), _i16(s.az_g * 1000),
            _i16(s.p_rad_s * 1000), _i16(s.q_rad_s * 1000), _i16(s.r_rad_s * 1000), 0, 0, 0,
            1500)


def _aoa_ssa(s: Any, f: Frame) -> Values:
    return (_us(s.t_s), math.degrees(s.alpha_rad), math.degrees(s.beta_rad))


def _throttle_pwm(s: Any) -> int:
    return int(round(1000 + 1000 * max(0.0, min(1.0, float(s.throttle)))))


def _rc_channels(s: Any, f: Frame) -> Values:
    return (_ms(s.t_s), 4, 1500, stick_pwm(s.eta_rad, f.params), _throttle_pwm(s), 1500,
            *([UINT16_UNUSED] * 14), 255)


def _servo_output_raw(s: Any, f: Frame) -> Values:
    return (_us(s.t_s) & 0xFFFFFFFF, 0, 1500, servo_pwm(s.delta_rad, f.params),
            _throttle_pwm(s), 1500, *([0] * 12))


def _vfr_hud(s: Any, f: Frame) -> Values:
    heading = int(round(math.degrees(s.yaw_rad))) % 360
    climb = s.airspeed_m_s * math.sin(s.pitch_rad - s.alpha_rad)
    throttle = int(round(100 * max(0.0, min(1.0, float(s.throttle)))))
    return (s.airspeed_m_s, s.airspeed_m_s, heading, throttle, s.altitude_m, climb)


def _sys_status(s: Any, f: Frame) -> Values:
    c = {k: min(65535, v) for k, v in f.counters.items()}
    return (_SENSORS, _SENSORS, _SENSORS, min(1000, f.load_permille), 12600, -1, -1, 0,
            c.get("parse_errors", 0), c.get("signing_rejects", 0), c.get("param_refused", 0),
            c.get("tx_dropped", 0), 0, 0, 0, 0)


def _system_time(s: Any, f: Frame) -> Values:
    return (_us(f.boot_unix_s + f.now_s), _ms(f.now_s))


def _exc_id(s: Any, f: Frame) -> Values:
    return (_ms(f.now_s), b"EXC_ID", f.exc_id)


_Encoder = Callable[[Any, Frame], Values]
_ENCODERS: dict[int, _Encoder] = {
    0: lambda s, f: _HEARTBEAT, 1: _sys_status, 2: _system_time, 26: _scaled_imu,
    30: _attitude, 36: _servo_output_raw, 65: _rc_channels, 74: _vfr_hud, 105: _highres_imu,
    252: _exc_id, 11020: _aoa_ssa,
}


def encode_stream(msg_id: int, sample: Any, frame: Frame) -> Values:
    """Field values of stream ``msg_id`` for ``sample`` (a SensorSample) and ``frame``."""
    return _ENCODERS[msg_id](sample, frame)


def stream_message(msg_id: int, values: Values) -> mavlink.MAVLink_message:
    """The pymavlink message object of ``values`` (for one-shot replies and signed links)."""
    return mavlink.mavlink_map[msg_id](*values)
