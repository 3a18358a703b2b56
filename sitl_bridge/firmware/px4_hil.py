"""PX4's ``simulator_mavlink`` HIL interface, sans I/O: HIL_ACTUATOR_CONTROLS in, sensors out.

Messages (MAVLink 2, common dialect; units per the MAVLink definitions and PX4's use of them):

- HIL_SENSOR (every physics step): specific force [m/s², body FRD; level ≈ (g sin θ, 0,
  −g cos θ)], rates [rad/s, FRD], magnetometer [gauss, body], abs_pressure and diff_pressure
  [hPa], pressure_alt [m], temperature [°C], fields_updated 0x1FFF (accel, gyro, mag, baro,
  diff pressure, temperature, pressure altitude), id 0 — the instance PX4's lock-step runs on;
- HIL_GPS (10 Hz of physics time): lat/lon [degE7], alt [mm, MSL], eph/epv [cm], vel and
  vn/ve/vd [cm/s], cog [cdeg; 65535 unknown at rest], fix_type 3, satellites_visible 10;
- HEARTBEAT (1 Hz of physics time, and first): the simulator (type fixed wing, autopilot
  invalid: not a flight controller).

Lock-step on time_usec (:class:`Px4HilSession`): HIL_SENSOR with time_usec = physics time is
sent; PX4 answers with one HIL_ACTUATOR_CONTROLS carrying the same time_usec; only that answer
steps the physics (one step, e.g. 4 ms) and releases the next HIL_SENSOR. Answers with another
time_usec are counted as stale and ignored. Before PX4's first answer (it boots for ~20 steps
before its controllers run) the caller steps on a timeout (:meth:`Px4HilSession.on_timeout`,
paced by the server), with the outputs held at zero (disarmed).

Other messages from PX4 (its HEARTBEAT; COMMAND_LONG SET_MESSAGE_INTERVAL asking for
HIL_STATE_QUATERNION, which PX4 only republishes as ground truth) are counted and ignored.

Actuators (:class:`Px4Mapping`, PX4's airframe 1030 plane): controls[7] elevator (+ nose up),
[5] left / [6] right aileron (roll right: −1 / +1), [2] rudder (+ yaw right), [4] throttle
(0–1); ``mode & 128`` = armed (starts a ground start's takeoff run).

PX4 marks a sensor stale after 100 identical values: the session refuses a driver without sensor
noise on the channels PX4 validates (see
:data:`~sitl_bridge.firmware.airframe_driver.PX4_MIN_NOISE`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from fastcrc.crc16 import mcrf4xx
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # common messages, as transport

from sitl_bridge.firmware.airframe_driver import (
    AirframeDriver,
    SurfaceCommand,
    surfaces_from_normalized,
)
from sitl_bridge.firmware.ardupilot_json import FirmwareProtocolError
from sitl_bridge.firmware.options import DEFAULT_HOME
from sitl_bridge.server.transport import frame_values

__all__ = ["Px4Mapping", "Px4HilSession", "MavlinkStreamDecoder", "ActuatorControls",
           "FIELDS_UPDATED_ALL", "DEFAULT_HOME", "decode_actuator_controls"]

FIELDS_UPDATED_ALL = 0x1FFF
_EARTH_RADIUS_M = 6378137.0
_ID_SENSOR = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
_ID_GPS = mavlink.MAVLINK_MSG_ID_HIL_GPS
_ID_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_ID_ACTUATORS = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS


@dataclass(frozen=True)
class ActuatorControls:
    """A decoded HIL_ACTUATOR_CONTROLS: time_usec, controls[16], mode, flags."""

    time_usec: int
    controls: tuple[float, ...]
    mode: int
    flags: int

    @property
    def armed(self) -> bool:
        """``mode & 128`` (MAV_MODE_FLAG_SAFETY_ARMED)."""
        return bool(self.mode & 128)


_ACT_CLS = mavlink.mavlink_map[_ID_ACTUATORS]


def _wire_slices(cls: Any) -> dict[str, slice]:
    """Where each field of ``cls`` sits in its unpacked wire-order tuple."""
    out: dict[str, slice] = {}
    i = 0
    for name, length in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
        n = length or 1  # array_lengths is in wire (ordered) order
        out[name] = slice(i, i + n)
        i += n
    return out


_ACT_SLICES = _wire_slices(_ACT_CLS)


def decode_actuator_controls(payload: bytes) -> ActuatorControls:
    """Decode a HIL_ACTUATOR_CONTROLS payload (MAVLink 2 trailing zeros restored)."""
    st = _ACT_CLS.unpacker
    vals: tuple[Any, ...] = st.unpack(payload.ljust(st.size, b"\0")[:st.size])
    f = _ACT_SLICES
    return ActuatorControls(int(vals[f["time_usec"]][0]),
                            tuple(float(c) for c in vals[f["controls"]]),
                            int(vals[f["mode"]][0]), int(vals[f["flags"]][0]))


class MavlinkStreamDecoder:
    """Frames of a MAVLink byte stream (v1 and v2, CRC checked), as (msg_id, payload) pairs.

    Bytes before a frame start and frames with a bad CRC are skipped and counted; unknown
    message ids too (their CRC cannot be checked).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.errors = 0

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        """Complete frames in the stream so far."""
        buf = self._buf
        buf += data
        out: list[tuple[int, bytes]] = []
        i, n = 0, len(buf)
        while i < n:
            magic = buf[i]
            if magic not in (0xFD, 0xFE):
                i += 1
                self.errors += 1
                continue
            v2 = magic == 0xFD
            hdr = 10 if v2 else 6
            if n - i < hdr:
                break
            length = buf[i + 1]
            sig = 13 if v2 and buf[i + 2] & 0x01 else 0
            total = hdr + length + 2 + sig
            if n - i < total:
                break
            msg_id = (buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16) if v2 else buf[i + 5]
            cls = mavlink.mavlink_map.get(msg_id)
            body = bytes(buf[i + 1:i + hdr + length])
            crc = buf[i + hdr + length] | buf[i + hdr + length + 1] << 8
            if cls is None or mcrf4xx(body + bytes((cls.crc_extra,))) != crc:
                self.errors += 1
                i += 1
                continue
            out.append((msg_id, bytes(buf[i + hdr:i + hdr + length])))
            i += total
        del buf[:i]
        return out


@dataclass(frozen=True)
class Px4Mapping:
    """0-based indices into HIL_ACTUATOR_CONTROLS.controls (PX4 airframe 1030 by default)."""

    elevator: int = 7
    left_aileron: int = 5
    right_aileron: int = 6
    rudder: int = 2
    throttle: int = 4

    def command(self, act: ActuatorControls, driver: AirframeDriver, *,
                mechanical_trim: bool = True) -> SurfaceCommand:
        """The surface command of one actuator message."""
        c = act.controls
        aileron = 0.5 * (c[self.right_aileron] - c[self.left_aileron])
        return surfaces_from_normalized(c[self.elevator], aileron, c[self.rudder],
                                        c[self.throttle], driver.trim, driver.config,
                                        armed=act.armed, mechanical_trim=mechanical_trim)


class Px4HilSession:
    """One firmware connection's lock-step state.

    Parameters
    ----------
    driver : the airframe; its step must be a whole number of microseconds and it must have
        sensor noise (PX4's stale-data check).
    mapping : controls → surfaces. home : latitude, longitude [deg] of the position origin.
    gps_rate_hz, heartbeat_rate_hz : in physics time.
    """

    def __init__(self, driver: AirframeDriver, mapping: Px4Mapping | None = None, *,
                 home: tuple[float, float] = DEFAULT_HOME, gps_rate_hz: float = 10.0,
                 heartbeat_rate_hz: float = 1.0, mechanical_trim: bool = True) -> None:
        noise = driver.options.noise
        if noise is None or min(noise.accel_m_s2 + noise.gyro_rad_s) <= 0.0 or \
                min(noise.mag_gauss, noise.abs_pressure_pa, noise.diff_pressure_pa) <= 0.0:
            raise FirmwareProtocolError(
                "PX4 needs sensor noise on accel, gyro, mag, baro and diff pressure (it marks "
                f"a sensor stale after 100 identical values); got noise={noise!r}")
        step_us = driver.options.step_s * 1e6
        if abs(step_us - round(step_us)) > 1e-6:
            raise FirmwareProtocolError(f"physics step must be whole microseconds, got "
                                        f"{step_us!r} us")
        self.driver, self.mapping, self.home = driver, mapping or Px4Mapping(), home
        self.mechanical_trim = mechanical_trim
        self.step_us = int(round(step_us))
        self._gps_every = max(1, round(1e6 / (gps_rate_hz * self.step_us)))
        self._hb_every = max(1, round(1e6 / (heartbeat_rate_hz * self.step_us)))
        self.steps = self.stale = self.ignored = self.timeout_steps = 0
        self.first_answer = False
        self.seq = 0
        self.counts = {"HIL_SENSOR": 0, "HIL_GPS": 0, "HEARTBEAT": 0}
        self.last_command: SurfaceCommand | None = None
        self._idle = surfaces_from_normalized(0.0, 0.0, 0.0, 0.0, driver.trim, driver.config,
                                              armed=False, mechanical_trim=mechanical_trim)

    @property
    def time_usec(self) -> int:
        """time_usec of the HIL_SENSOR waiting for its answer (physics time + one step)."""
        return (self.steps + 1) * self.step_us

    def start(self) -> bytes:
        """The first frames of a connection: HEARTBEAT, then HIL_SENSOR (and HIL_GPS)."""
        return self._heartbeat() + self._sensor_frames()

    def on_message(self, msg_id: int, payload: bytes) -> bytes | None:
        """Frames to send after one received message (None: nothing, keep waiting)."""
        if msg_id != _ID_ACTUATORS:
            self.ignored += 1
            return None
        act = decode_actuator_controls(payload)
        if act.time_usec != self.time_usec:
            self.stale += 1
            return None
        self.first_answer = True
        cmd = self.mapping.command(act, self.driver, mechanical_trim=self.mechanical_trim)
        return self._advance(cmd)

    def on_timeout(self) -> bytes | None:
        """Before PX4's first answer: step with the outputs at rest; after it: nothing."""
        if self.first_answer:
            return None
        self.timeout_steps += 1
        return self._advance(self._idle)

    def _advance(self, cmd: SurfaceCommand) -> bytes:
        self.last_command = cmd
        self.driver.step(cmd)
        self.steps += 1
        out = self._sensor_frames()
        if self.steps % self._hb_every == 0:
            out = self._heartbeat() + out
        return out

    def _frame(self, msg_id: int, values: tuple[object, ...], name: str) -> bytes:
        self.counts[name] += 1
        frame = frame_values(msg_id, values, self.seq)
        self.seq = (self.seq + 1) & 0xFF
        return frame

    def _heartbeat(self) -> bytes:
        return self._frame(_ID_HEARTBEAT, (mavlink.MAV_TYPE_FIXED_WING,
                                           mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                           mavlink.MAV_STATE_ACTIVE, 3), "HEARTBEAT")

    def _sensor_frames(self) -> bytes:
        s, t = self.driver.state, self.time_usec
        a, g, m = s.accel_m_s2, s.gyro_rad_s, s.mag_gauss
        out = self._frame(_ID_SENSOR, (t, a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2],
                                       s.abs_pressure_pa / 100.0, s.diff_pressure_pa / 100.0,
                                       s.pressure_altitude_m, s.temperature_c,
                                       FIELDS_UPDATED_ALL, 0), "HIL_SENSOR")
        if self.steps % self._gps_every == 0:
            out += self._gps(t)
        return out

    def _gps(self, t: int) -> bytes:
        s = self.driver.state
        north, east, down = s.position_ned_m
        lat0 = math.radians(self.home[0])
        lat = self.home[0] + math.degrees(north / _EARTH_RADIUS_M)
        lon = self.home[1] + math.degrees(east / (_EARTH_RADIUS_M * math.cos(lat0)))
        alt_m = self.driver.trim.altitude_m - down
        vn, ve, vd = s.velocity_ned_m_s
        speed = math.hypot(vn, ve)
        cog = 65535 if speed < 0.2 else int(round(math.degrees(math.atan2(ve, vn)) * 100)) % 36000
        return self._frame(_ID_GPS, (t, 3, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                     int(round(alt_m * 1000)), 30, 40,
                                     min(int(round(speed * 100)), 65534), _cm(vn), _cm(ve),
                                     _cm(vd), cog, 10, 0, 0), "HIL_GPS")

    def stats(self) -> dict[str, int | float]:
        """Counters: steps (answered and on timeout), stale answers, ignored messages,
        departures from the model's envelope, frames sent per message, physics time [s]."""
        return {"steps": self.steps, "timeout_steps": self.timeout_steps, "stale": self.stale,
                "ignored": self.ignored, "departures": self.driver.departures,
                **{f"sent_{k}": v for k, v in self.counts.items()},
                "physics_time_s": self.driver.time_s}


def _cm(v_m_s: float) -> int:
    return max(-32767, min(32767, int(round(v_m_s * 100))))

