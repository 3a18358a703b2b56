"""What the firmware physics servers pass around: surface commands, sensor noise, the state.

Pure data and small conversions (SI and radians): :class:`SurfaceCommand` (the model's surface
conventions), :func:`surfaces_from_normalized` (firmware-convention outputs → command),
:class:`NoiseSpec` (what the firmware reads, how noisy), :class:`PhysicsState` (one step's
output), :func:`euler_to_quaternion`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from sitl_bridge.config import DEFAULT_SENSOR_SIGMA, SimConfig
from sitl_bridge.model.atmosphere import G0
from sitl_bridge.model.plant import TrimResult

__all__ = ["SurfaceCommand", "NoiseSpec", "PX4_MIN_NOISE", "project_noise", "PhysicsState",
           "euler_to_quaternion", "surfaces_from_normalized"]


class SurfaceCommand(NamedTuple):
    """Surface commands in the model's conventions [rad] (before actuators) and throttle [0–1].

    ``armed``: the firmware's arming state (starts the takeoff run of a ground start).
    An immutable named tuple rather than a frozen dataclass: one is built per firmware frame
    (thousands per second), and a frozen dataclass costs several times more to construct.
    """

    elevator_rad: float
    aileron_rad: float = 0.0
    rudder_rad: float = 0.0
    throttle: float = 0.0
    armed: bool = True


@dataclass(frozen=True)
class NoiseSpec:
    """White-noise standard deviations of what the firmware reads (0 = that channel exact).

    accel [m/s²] and gyro [rad/s] per body axis, mag [gauss], pressures [Pa], temperature [°C],
    airspeed [m/s], GNSS position [m] and velocity [m/s].
    """

    accel_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mag_gauss: float = 0.0
    abs_pressure_pa: float = 0.0
    diff_pressure_pa: float = 0.0
    temperature_c: float = 0.0
    airspeed_m_s: float = 0.0
    gps_position_m: float = 0.0
    gps_velocity_m_s: float = 0.0

    def values(self) -> tuple[float, ...]:
        """The 19 sigmas in draw order (accel ×3, gyro ×3, mag ×3, p, dp, T, V, pos ×3, vel ×3)."""
        m, pos, vel = self.mag_gauss, self.gps_position_m, self.gps_velocity_m_s
        return (*self.accel_m_s2, *self.gyro_rad_s, m, m, m, self.abs_pressure_pa,
                self.diff_pressure_pa, self.temperature_c, self.airspeed_m_s, pos, pos, pos,
                vel, vel, vel)

    def floor(self, other: NoiseSpec) -> NoiseSpec:
        """Each sigma at least ``other``'s (to keep noise on where the firmware needs it)."""
        def mx(a: float, b: float) -> float:
            return a if a > b else b
        return NoiseSpec(
            tuple(mx(a, b) for a, b in zip(self.accel_m_s2, other.accel_m_s2, strict=True)),  # type: ignore[arg-type]
            tuple(mx(a, b) for a, b in zip(self.gyro_rad_s, other.gyro_rad_s, strict=True)),  # type: ignore[arg-type]
            mx(self.mag_gauss, other.mag_gauss), mx(self.abs_pressure_pa, other.abs_pressure_pa),
            mx(self.diff_pressure_pa, other.diff_pressure_pa),
            mx(self.temperature_c, other.temperature_c), mx(self.airspeed_m_s, other.airspeed_m_s),
            mx(self.gps_position_m, other.gps_position_m),
            mx(self.gps_velocity_m_s, other.gps_velocity_m_s))

    @property
    def any(self) -> bool:
        """True when at least one channel is noisy."""
        return any(s > 0.0 for s in self.values())


#: The smallest noise that keeps PX4's sensor validators from declaring the data stale (the
#: px4-sitl notes: accel 0.05 m/s², gyro 0.002 rad/s, mag 3 mG, baro and dp 0.01 hPa).
PX4_MIN_NOISE = NoiseSpec((0.05, 0.05, 0.05), (0.002, 0.002, 0.002), 0.003, 1.0, 1.0, 0.01,
                          0.05, 0.02, 0.02)


def project_noise(noise_scale: float) -> NoiseSpec:
    """The project's sensor noise (:data:`sitl_bridge.config.DEFAULT_SENSOR_SIGMA`) × scale.

    Channels the project has no sigma for (mag, pressures, GNSS) get the PX4 floor × scale.
    """
    s, sig, f = noise_scale, DEFAULT_SENSOR_SIGMA, PX4_MIN_NOISE
    return NoiseSpec(
        (sig["ax_g"] * G0 * s, sig["ay_g"] * G0 * s, sig["az_g"] * G0 * s),
        (sig["p_rad_s"] * s, sig["q_rad_s"] * s, sig["r_rad_s"] * s),
        f.mag_gauss * s, f.abs_pressure_pa * s, f.diff_pressure_pa * s, f.temperature_c * s,
        sig["airspeed_m_s"] * s, f.gps_position_m * s, f.gps_velocity_m_s * s)


class PhysicsState(NamedTuple):
    """What the firmware reads after a step (noisy where :class:`NoiseSpec` says so).

    An immutable named tuple (one per frame; see :class:`SurfaceCommand`).

    time_s : physics time since start [s]. phase : "ground", "takeoff" or "flight".
    gyro_rad_s : body rates p, q, r (FRD). accel_m_s2 : specific force, body FRD (level:
    [g sin θ, 0, −g cos θ]). velocity_ned_m_s, position_ned_m : from home (down positive).
    euler_rad : roll, pitch, yaw (3-2-1). quaternion : (w, x, y, z) body→NED.
    altitude_m : above sea level (ISA altitude of the model). airspeed_m_s : true airspeed.
    abs_pressure_pa, diff_pressure_pa (½ρV²), temperature_c, pressure_altitude_m : air data.
    mag_gauss : body-axis magnetometer. alpha_rad : true angle of attack (exact).
    """

    time_s: float
    phase: str
    gyro_rad_s: tuple[float, float, float]
    accel_m_s2: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    position_ned_m: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    altitude_m: float
    airspeed_m_s: float
    abs_pressure_pa: float
    diff_pressure_pa: float
    temperature_c: float
    pressure_altitude_m: float
    mag_gauss: tuple[float, float, float]
    alpha_rad: float = 0.0


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float,
                                                                           float]:
    """(w, x, y, z) of the 3-2-1 (ZYX) Euler angles [rad], body→NED."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def surfaces_from_normalized(elevator: float | None, aileron: float | None,
                             rudder: float | None, throttle: float | None, trim: TrimResult,
                             config: SimConfig, *, armed: bool = True,
                             mechanical_trim: bool = True) -> SurfaceCommand:
    """A :class:`SurfaceCommand` from firmware-convention normalized outputs.

    Firmware conventions (ArduPilot's and PX4's): elevator +1 = full nose up, aileron +1 = full
    roll right, rudder +1 = full yaw right (each ±1 = ± ``config.elevator_limit_rad``, the
    project's surface travel), throttle 0–1. ``None`` (an output the firmware does not drive
    yet, e.g. a PWM of 0 at boot) holds the trim value. ``mechanical_trim``: zero elevator is
    the model's trim deflection (the linkage is trimmed, as on a real airplane); off: zero is
    zero deflection.
    """
    lim = config.elevator_limit_rad
    de0 = trim.delta_trim_rad if mechanical_trim else 0.0
    de = trim.delta_trim_rad if elevator is None else de0 - elevator * lim
    da = trim.inputs[1] if aileron is None else -aileron * lim
    dr = trim.inputs[2] if rudder is None else -rudder * lim
    thr = trim.throttle if throttle is None else throttle
    return SurfaceCommand(de, da, dr, thr, armed)
