"""ArduPilot's SITL JSON physics interface, sans I/O: servo packets in, JSON state lines out.

Packet (ArduPilot → physics, little endian; ArduPilot's libraries/SITL/examples/JSON/readme.md):
``uint16 magic, uint16 frame_rate, uint32 frame_count, uint16 pwm[N]`` with magic 18458 and
N = 16 (40 bytes), or magic 29569 and N = 32 (72 bytes, ``SERVO_32_ENABLE 1``).

Reply (physics → ArduPilot): one JSON object per datagram between newlines, keys ``timestamp``
[s, physics time], ``imu.gyro`` [rad/s, body FRD], ``imu.accel_body`` [m/s², specific force,
body FRD], ``position`` [m, NED from home], ``quaternion`` [w, x, y, z], ``attitude`` [rad, roll,
pitch, yaw], ``velocity`` [m/s, NED] and ``airspeed`` [m/s, true]. ArduPilot finds keys by
substring search, so no key is a prefix of one before it (``velocity`` is the only velocity).

frame_count rules (:class:`FrameTracker`): a new count (one more than the last, or the first)
steps the physics once; the same count again (ArduPilot re-sends a frame it got no answer to)
is answered with the same state and never steps; a lower count means the firmware restarted:
the physics resets and the frame is the first of a new run; a count more than one ahead steps
once and counts the frames missed in between.

Servo mapping (:class:`ServoMap`): SERVOn_FUNCTION 4 aileron, 19 elevator, 21 rudder, 70
throttle, with SERVOn_MIN/MAX/TRIM/REVERSED, read from the same ``.parm`` defaults file the
firmware is started with, so both sides always agree. Surfaces are normalized about TRIM
(±1 at MAX/MIN), the throttle from MIN (0) to MAX (1); a PWM of 0 (not driven yet) holds trim.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass

from groundtune.errors import GroundtuneError
from sitl_bridge.firmware.airframe_driver import (
    AirframeDriver,
    PhysicsState,
    SurfaceCommand,
    surfaces_from_normalized,
)

__all__ = ["MAGIC_16", "MAGIC_32", "ServoPacket", "ServoMap", "ServoChannel", "FrameTracker",
           "FirmwareProtocolError", "ArduPilotSession", "decode_servo_packet", "encode_state",
           "encode_servo_packet", "parse_parm", "FUNCTION_NAMES"]

MAGIC_16 = 18458
MAGIC_32 = 29569
_HEADER = struct.Struct("<HHI")
_LAYOUT = {MAGIC_16: (16, struct.Struct("<HHI16H")), MAGIC_32: (32, struct.Struct("<HHI32H"))}
#: SERVOn_FUNCTION values the airframe reads → the surface they drive.
FUNCTION_NAMES: dict[int, str] = {4: "aileron", 19: "elevator", 21: "rudder", 70: "throttle"}


class FirmwareProtocolError(GroundtuneError, ValueError):
    """Bytes from the firmware (or a defaults file) that do not follow the documented format."""


@dataclass(frozen=True)
class ServoPacket:
    """One decoded servo packet: magic (layout), frame_rate [Hz], frame_count, PWM [µs]."""

    magic: int
    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]


def decode_servo_packet(data: bytes) -> ServoPacket:
    """Decode a 40-byte (magic 18458) or 72-byte (magic 29569) servo packet.

    Raises
    ------
    FirmwareProtocolError
        For an unknown magic or a length that does not match the magic's layout.
    """
    if len(data) < _HEADER.size:
        raise FirmwareProtocolError(f"servo packet of {len(data)} bytes is shorter than its "
                                    f"{_HEADER.size}-byte header")
    magic = _HEADER.unpack_from(data)[0]
    layout = _LAYOUT.get(magic)
    if layout is None:
        raise FirmwareProtocolError(f"unknown servo packet magic {magic}; valid: {MAGIC_16} "
                                    f"(16 channels), {MAGIC_32} (32 channels)")
    n, st = layout
    if len(data) != st.size:
        raise FirmwareProtocolError(f"servo packet with magic {magic} must be {st.size} bytes "
                                    f"({n} channels), got {len(data)}")
    vals = st.unpack(data)
    return ServoPacket(vals[0], vals[1], vals[2], vals[3:])


def encode_servo_packet(frame_count: int, pwm: tuple[int, ...], frame_rate: int = 400) -> bytes:
    """The packet ArduPilot would send (16 or 32 channels by ``len(pwm)``), for clients."""
    if len(pwm) not in (16, 32):
        raise FirmwareProtocolError(f"pwm must have 16 or 32 channels, got {len(pwm)}")
    magic = MAGIC_16 if len(pwm) == 16 else MAGIC_32
    return _LAYOUT[magic][1].pack(magic, frame_rate, frame_count, *pwm)


def parse_parm(text: str, source: str = "<parm>") -> dict[str, float]:
    """Parameters of an ArduPilot ``.parm`` file (``NAME VALUE`` or ``NAME,VALUE``; ``#`` comments).

    Raises
    ------
    FirmwareProtocolError
        For a line that is neither a comment nor a name and a number.
    """
    out: dict[str, float] = {}
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].replace(",", " ").replace("\t", " ").strip()
        if not line:
            continue
        parts = line.split()
        try:
            if len(parts) != 2:
                raise ValueError
            out[parts[0].upper()] = float(parts[1])
        except ValueError:
            raise FirmwareProtocolError(f"{source}:{no}: expected 'NAME VALUE', got "
                                        f"{raw.strip()!r}") from None
    return out


@dataclass(frozen=True)
class ServoChannel:
    """One servo output: 0-based channel index, PWM range [µs], reversal."""

    index: int
    pwm_min: float
    pwm_max: float
    pwm_trim: float
    reversed: bool = False

    def surface(self, pwm: int) -> float | None:
        """Normalized surface output in [−1, 1] about trim (None for PWM 0: not driven)."""
        if pwm == 0:
            return None
        span = (self.pwm_max - self.pwm_trim) if pwm >= self.pwm_trim else \
            (self.pwm_trim - self.pwm_min)
        v = (pwm - self.pwm_trim) / span if span > 0.0 else 0.0
        v = min(max(v, -1.0), 1.0)
        return -v if self.reversed else v

    def throttle(self, pwm: int) -> float | None:
        """Throttle in [0, 1] from MIN to MAX (None for PWM 0)."""
        if pwm == 0:
            return None
        span = self.pwm_max - self.pwm_min
        v = min(max((pwm - self.pwm_min) / span if span > 0.0 else 0.0, 0.0), 1.0)
        return 1.0 - v if self.reversed else v


@dataclass(frozen=True)
class ServoMap:
    """Which servo channel drives which surface (None: that surface holds trim)."""

    elevator: ServoChannel | None
    aileron: ServoChannel | None
    rudder: ServoChannel | None
    throttle: ServoChannel | None

    @classmethod
    def from_params(cls, params: Mapping[str, float]) -> ServoMap:
        """From SERVOn_FUNCTION/MIN/MAX/TRIM/REVERSED (n = 1…32; ArduPilot's defaults for the
        range: 1100/1900/1500)."""
        found: dict[str, ServoChannel] = {}
        for n in range(1, 33):
            func = params.get(f"SERVO{n}_FUNCTION")
            name = FUNCTION_NAMES.get(int(func)) if func is not None else None
            if name is None or name in found:
                continue
            found[name] = ServoChannel(
                n - 1, params.get(f"SERVO{n}_MIN", 1100.0), params.get(f"SERVO{n}_MAX", 1900.0),
                params.get(f"SERVO{n}_TRIM", 1500.0), params.get(f"SERVO{n}_REVERSED", 0.0) != 0)
        return cls(found.get("elevator"), found.get("aileron"), found.get("rudder"),
                   found.get("throttle"))

    def normalized(self, pwm: tuple[int, ...]) -> tuple[float | None, float | None,
                                                         float | None, float | None]:
        """(elevator, aileron, rudder, throttle) normalized from a packet's PWM values."""
        n = len(pwm)
        e, a, r, t = self.elevator, self.aileron, self.rudder, self.throttle
        return (e.surface(pwm[e.index]) if e is not None and e.index < n else None,
                a.surface(pwm[a.index]) if a is not None and a.index < n else None,
                r.surface(pwm[r.index]) if r is not None and r.index < n else None,
                t.throttle(pwm[t.index]) if t is not None and t.index < n else None)


class FrameTracker:
    """frame_count bookkeeping: ``classify`` says what a packet means and counts it."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.frames = self.repeats = self.restarts = self.missed = self.gaps = 0

    def classify(self, frame_count: int) -> str:
        """"new" (step), "gap" (step; frames were missed), "repeat" (answer, no step) or
        "restart" (reset, then step)."""
        last = self.last
        self.last = frame_count
        if last is None:
            self.frames += 1
            return "new"
        if frame_count == last:
            self.repeats += 1
            return "repeat"
        if frame_count < last:
            self.restarts += 1
            self.frames += 1
            return "restart"
        self.frames += 1
        if frame_count > last + 1:
            self.gaps += 1
            self.missed += frame_count - last - 1
            return "gap"
        return "new"


_REPLY = ('\n{"timestamp":%.6f,"imu":{"gyro":[%.8g,%.8g,%.8g],"accel_body":[%.8g,%.8g,%.8g]},'
          '"position":[%.5f,%.5f,%.5f],"quaternion":[%.9g,%.9g,%.9g,%.9g],'
          '"attitude":[%.9g,%.9g,%.9g],"velocity":[%.6f,%.6f,%.6f],"airspeed":%.6f}\n')


def encode_state(s: PhysicsState) -> bytes:
    """The JSON reply line (leading and trailing newline) for one physics state."""
    g, a, p, q, e, v = (s.gyro_rad_s, s.accel_m_s2, s.position_ned_m, s.quaternion, s.euler_rad,
                        s.velocity_ned_m_s)
    return (_REPLY % (s.time_s, g[0], g[1], g[2], a[0], a[1], a[2], p[0], p[1], p[2], q[0], q[1],
                      q[2], q[3], e[0], e[1], e[2], v[0], v[1], v[2], s.airspeed_m_s)).encode()


class ArduPilotSession:
    """One physics server's protocol state: packets in, replies out, lock-step.

    Parameters
    ----------
    driver : the airframe (its step is the physics time of one frame).
    servo_map : channel → surface mapping.
    mechanical_trim : see :func:`surfaces_from_normalized`.
    takeoff_throttle : for a ground start, the throttle above which the firmware counts as armed
        (the servo packet carries no arming state; a disarmed ArduPlane holds its minimum).
    """

    def __init__(self, driver: AirframeDriver, servo_map: ServoMap, *,
                 mechanical_trim: bool = True, takeoff_throttle: float = 0.1) -> None:
        self.driver = driver
        self.servo_map = servo_map
        self.mechanical_trim = mechanical_trim
        self.takeoff_throttle = takeoff_throttle
        self.tracker = FrameTracker()
        self.bad_packets = 0
        self.layouts: dict[int, int] = {}
        self.last_command: SurfaceCommand | None = None
        self._reply = encode_state(driver.state)

    def handle(self, data: bytes) -> tuple[bytes | None, str]:
        """The reply to one datagram and what it was ("new", "gap", "repeat", "restart",
        "bad")."""
        try:
            pkt = decode_servo_packet(data)
        except FirmwareProtocolError:
            self.bad_packets += 1
            return None, "bad"
        self.layouts[pkt.magic] = self.layouts.get(pkt.magic, 0) + 1
        kind = self.tracker.classify(pkt.frame_count)
        if kind == "repeat":
            return self._reply, kind
        if kind == "restart":
            self.driver.reset()
        e, a, r, t = self.servo_map.normalized(pkt.pwm)
        armed = t is not None and t > self.takeoff_throttle
        cmd = surfaces_from_normalized(e, a, r, t, self.driver.trim, self.driver.config,
                                       armed=armed, mechanical_trim=self.mechanical_trim)
        self.last_command = cmd
        self._reply = encode_state(self.driver.step(cmd))
        return self._reply, kind

    def stats(self) -> dict[str, int | float]:
        """Counters: frames stepped, repeats, restarts, gaps, frames missed, bad packets,
        packets per layout, departures from the model's envelope, physics time [s]."""
        t = self.tracker
        return {"frames": t.frames, "repeats": t.repeats, "restarts": t.restarts,
                "gaps": t.gaps, "missed": t.missed, "bad_packets": self.bad_packets,
                "packets_16ch": self.layouts.get(MAGIC_16, 0),
                "packets_32ch": self.layouts.get(MAGIC_32, 0),
                "departures": self.driver.departures, "physics_time_s": self.driver.time_s}
