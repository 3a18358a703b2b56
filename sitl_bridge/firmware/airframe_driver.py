"""The shared pure core of the firmware physics servers: the airframe advanced step by step.

:class:`AirframeDriver` holds the nonlinear airframe (any :class:`~sitl_bridge.model.plant.Plant`;
the calibrated Ultra Stick 120 by default, on the compiled path of
:mod:`sitl_bridge.model._jit` when numba is present) and advances it by one fixed physics step
per call of :meth:`AirframeDriver.step`, from surface commands in the model's own conventions
(:class:`SurfaceCommand`: radians, elevator/aileron/rudder positive trailing edge down / right
aileron down / trailing edge left, i.e. nose down, roll left, nose left; throttle 0–1).

Actuators (:mod:`sitl_bridge.fcs.actuator`): every surface command passes the transport delay,
then the first-order lag with position and rate limits of the scenario's :class:`SimConfig`; the
elevator lag is integrated with the airframe (inside RK4, as in :mod:`sitl_bridge.sim`), aileron
and rudder lags are advanced exactly over each physics step (then rate-limited); the throttle
follows through the ESC/motor lag ``throttle_lag_s``. Commands are held over a physics step,
so the transport delay takes effect at the first step boundary at or after it. Turbulence
(``turbulence_w20_m_s`` > 0): :class:`~sitl_bridge.fcs.turbulence.DrydenTurbulence` updated
once per physics step. Sensor noise (:class:`NoiseSpec`, optional): white Gaussian noise on
what the firmware reads.

Start (:class:`DriverOptions.start`):

- ``"air"``: trimmed straight and level at the configuration's airspeed and altitude, heading
  ``heading_rad``; the first step flies on from there.
- ``"ground"``: at rest on a runway whose elevation is the configuration's altitude (so the
  flight condition — airspeed and air density — is the test condition at the end of the run),
  nose at the trim attitude. Nothing moves until :attr:`SurfaceCommand.armed` is true; then a
  kinematic takeoff run accelerates it at ``takeoff_accel_m_s2`` along the heading (specific
  force consistent with the acceleration) until the trim airspeed, where it is released into
  free flight in the trimmed state. The model has no ground: after release a descent below the
  runway is flown through, not crashed.

:class:`PhysicsState` carries everything either protocol needs (body rates, specific force,
NED velocity, Euler angles and quaternion, position from home, true airspeed, static and
dynamic pressure, temperature, pressure altitude, magnetometer from a fixed earth field).
Pure: no sockets, clocks, files or printing; all randomness from ``numpy.random.SeedSequence``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from sitl_bridge.config import DEFAULT_SENSOR_SIGMA, SimConfig
from sitl_bridge.fcs.actuator import ActuatorSpec, TransportDelay, actuator_rate
from sitl_bridge.fcs.turbulence import DrydenTurbulence
from sitl_bridge.model._jit import FastPlant, make_fast_plant
from sitl_bridge.model.atmosphere import G0, isa
from sitl_bridge.model.integration import rk4_step
from sitl_bridge.model.plant import NO_GUST, Plant, TrimResult

__all__ = ["AirframeDriver", "DriverOptions", "NoiseSpec", "PhysicsState", "SurfaceCommand",
           "StartMode", "DEFAULT_MAG_FIELD_NED_GAUSS", "PX4_MIN_NOISE", "euler_to_quaternion",
           "project_noise", "surfaces_from_normalized"]

StartMode = Literal["air", "ground"]
START_MODES: tuple[str, ...] = ("air", "ground")
#: Earth magnetic field [gauss] in NED, roughly the World Magnetic Model near PX4's default home
#: (Zurich: 0.48 G, inclination 63°, declination 2.5°).
DEFAULT_MAG_FIELD_NED_GAUSS: tuple[float, float, float] = (0.2143, 0.0094, 0.4285)
_TOL = 1e-12


@dataclass(frozen=True)
class SurfaceCommand:
    """Surface commands in the model's conventions [rad] (before actuators) and throttle [0–1].

    ``armed``: the firmware's arming state (starts the takeoff run of a ground start).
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


@dataclass(frozen=True)
class DriverOptions:
    """How the driver runs.

    step_s : physics step [s] (one per firmware frame). start : "air" or "ground" (see module).
    heading_rad : initial heading. takeoff_accel_m_s2 : acceleration of the ground run.
    noise : sensor noise (None: exact). mag_field_ned_gauss : earth field [gauss, NED].
    seed : seeds noise and turbulence. fast : compiled path (None: when available).
    """

    step_s: float = 0.0025
    start: StartMode = "air"
    heading_rad: float = 0.0
    takeoff_accel_m_s2: float = 4.0
    noise: NoiseSpec | None = None
    mag_field_ned_gauss: tuple[float, float, float] = DEFAULT_MAG_FIELD_NED_GAUSS
    seed: int = 0
    fast: bool | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.step_s <= 0.1:
            raise ValueError(f"step_s must be in (0, 0.1] s, got {self.step_s!r}")
        if self.start not in START_MODES:
            raise ValueError(f"start must be one of {START_MODES}, got {self.start!r}")
        if not self.takeoff_accel_m_s2 > 0.0:
            raise ValueError(f"takeoff_accel_m_s2 must be > 0, got {self.takeoff_accel_m_s2!r}")


@dataclass(frozen=True)
class PhysicsState:
    """What the firmware reads after a step (noisy where :class:`NoiseSpec` says so).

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
    alpha_rad: float = field(default=0.0)


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float,
                                                                           float]:
    """(w, x, y, z) of the 3-2-1 (ZYX) Euler angles [rad], body→NED."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def _dcm(phi: float, th: float, psi: float) -> tuple[tuple[float, ...], ...]:
    """Body→NED rotation matrix rows of the 3-2-1 Euler angles."""
    sf, cf, st, ct, ss, cs = (math.sin(phi), math.cos(phi), math.sin(th), math.cos(th),
                              math.sin(psi), math.cos(psi))
    return ((ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss),
            (ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs),
            (-st, sf * ct, cf * ct))


def _lag(x: float, target: float, weight: float) -> float:
    return x + (target - x) * weight


class AirframeDriver:
    """The airframe, its actuators and sensors, advanced one fixed physics step at a time.

    Parameters
    ----------
    config : flight condition, actuator, noise scale and turbulence of the scenario.
    options : step, start mode, noise, seed (:class:`DriverOptions`).
    plant, trim : another airframe and its trim (default: the calibrated Ultra Stick 120).
    """

    def __init__(self, config: SimConfig | None = None, options: DriverOptions | None = None,
                 *, plant: Plant | None = None, trim: TrimResult | None = None) -> None:
        from sitl_bridge.sim import default_plant, default_trim

        self.config = SimConfig() if config is None else config
        self.options = DriverOptions() if options is None else options
        cfg = self.config
        self.plant: Plant = default_plant(cfg.prop_advance_ratio) if plant is None else plant
        if trim is None:
            trim = (default_trim(cfg.airspeed_m_s, cfg.altitude_m, cfg.prop_advance_ratio)
                    if plant is None else self.plant.trim(cfg.airspeed_m_s, cfg.altitude_m))
        self.trim = trim
        self._act = ActuatorSpec(cfg.actuator_tau_s, cfg.transport_delay_s,
                                 cfg.elevator_limit_rad, cfg.elevator_rate_limit_rad_s)
        want_fast = self.options.fast
        self._fast: FastPlant | None = (make_fast_plant(self.plant, self._act)
                                        if want_fast is None or want_fast else None)
        if want_fast and self._fast is None:
            raise ValueError("fast=True needs numba and the default UltraStick120 plant")
        n_sub = max(1, math.ceil(self.options.step_s * cfg.integration_rate_hz - 1e-9))
        self._sub_rate_hz = n_sub / self.options.step_s
        self._w_surface = 1.0 - math.exp(-self.options.step_s / cfg.actuator_tau_s)
        self._w_throttle = (1.0 if cfg.throttle_lag_s <= 0.0
                            else 1.0 - math.exp(-self.options.step_s / cfg.throttle_lag_s))
        self.reset()

    # ----------------------------------------------------------------- public API
    def reset(self) -> None:
        """Back to the start (time 0, same seed: a restarted firmware sees the same run)."""
        opts, trim, cfg = self.options, self.trim, self.config
        noise_ss, turb_ss = np.random.SeedSequence(opts.seed).spawn(2)
        self._rng = np.random.default_rng(noise_ss)
        self._sigma = list(opts.noise.values()) if opts.noise is not None and opts.noise.any \
            else None
        self._turb = None
        if cfg.turbulence_w20_m_s > 0.0:
            span = float(getattr(getattr(self.plant, "geometry", None), "span_m", 1.9))
            self._turb = DrydenTurbulence(cfg.turbulence_w20_m_s, cfg.altitude_m,
                                          cfg.airspeed_m_s, span, opts.step_s,
                                          np.random.default_rng(turb_ss))
        self._gust: tuple[float, ...] = NO_GUST
        x = list(trim.state)
        x[8], x[9], x[10] = opts.heading_rad, 0.0, 0.0
        self._x = [*x, trim.delta_trim_rad]
        self._home_alt_m = trim.altitude_m
        de0, da0, dr0, thr0 = trim.inputs[0], trim.inputs[1], trim.inputs[2], trim.inputs[3]
        self._delays = [TransportDelay(cfg.transport_delay_s, v) for v in (de0, da0, dr0)]
        self._cmd = [de0, da0, dr0]
        self._da, self._dr, self._thr = da0, dr0, thr0
        self._t = 0.0
        self._phase: str = "flight" if opts.start == "air" else "ground"
        self._ground_speed = 0.0
        self._run_accel = 0.0
        if self._phase == "ground":
            self._thr = 0.0
            self._set_ground_state(0.0)
        self._state = self._observe()

    @property
    def time_s(self) -> float:
        """Physics time since the start or the last reset [s]."""
        return self._t

    @property
    def phase(self) -> str:
        """"ground" (waiting for arming), "takeoff" (the run) or "flight"."""
        return self._phase

    @property
    def state(self) -> PhysicsState:
        """The latest state (what the last :meth:`step` returned, or the start)."""
        return self._state

    @property
    def true_state(self) -> tuple[float, ...]:
        """The 12 airframe states then the elevator [rad] (exact, for tests and truth)."""
        return tuple(self._x)

    @property
    def surfaces_rad(self) -> tuple[float, float, float, float]:
        """Actual elevator, aileron, rudder [rad] and throttle after the actuators."""
        return self._x[12], self._da, self._dr, self._thr

    def step(self, command: SurfaceCommand) -> PhysicsState:
        """Advance one physics step with ``command`` issued now; return the new state."""
        dt = self.options.step_s
        for delay, value in zip(self._delays, (command.elevator_rad, command.aileron_rad,
                                               command.rudder_rad), strict=True):
            delay.push(self._t, value)
        thr_cmd = min(max(command.throttle, 0.0), 1.0)
        self._cmd = [d.update(self._t) for d in self._delays]
        if self._phase == "flight":
            self._fly(dt)
        else:
            self._ground_step(dt, command.armed)
        t_end = self._t + dt
        self._advance_surfaces(dt)
        self._thr = _lag(self._thr, thr_cmd, self._w_throttle)
        self._t = t_end
        if self._turb is not None and self._phase == "flight":
            self._gust = self._turb.step()
        self._state = self._observe()
        return self._state

    # ----------------------------------------------------------------- internals
    def _fly(self, dt: float) -> None:
        u3 = (self._da, self._dr, self._thr)
        if self._fast is not None:
            xa = np.array(self._x, dtype=np.float64)
            self._fast.integrate(xa, 0.0, dt, 0, self._sub_rate_hz, self._cmd[0],
                                 np.array(u3, dtype=np.float64),
                                 np.asarray(self._gust, dtype=np.float64), 1e-9)
            self._x = xa.tolist()
            return
        h = 1.0 / self._sub_rate_hz
        t = 0.0
        while t < dt - 1e-9:
            step = min(h, dt - t)
            self._x = rk4_step(self._deriv, t, self._x, step)
            t += step

    def _deriv(self, _t: float, x: Sequence[float]) -> list[float]:
        d = self.plant.derivatives(x, (x[12], self._da, self._dr, self._thr), self._gust)
        d.append(actuator_rate(x[12], self._cmd[0], self._act))
        return d

    def _derivative_now(self) -> list[float]:
        if self._fast is not None:
            out = self._fast.derivatives(np.array(self._x, dtype=np.float64), self._cmd[0],
                                         np.array((self._da, self._dr, self._thr)),
                                         np.asarray(self._gust, dtype=np.float64))
            return out.tolist()  # type: ignore[no-any-return]
        return self._deriv(0.0, self._x)

    def _advance_surfaces(self, dt: float) -> None:
        act, w = self._act, self._w_surface
        rl = act.rate_limit_rad_s * dt
        for i in (1, 2):
            target = min(max(self._cmd[i], -act.limit_rad), act.limit_rad)
            cur = self._da if i == 1 else self._dr
            move = min(max((target - cur) * w, -rl), rl)
            if i == 1:
                self._da = cur + move
            else:
                self._dr = cur + move
        if self._phase != "flight":  # elevator lag outside the airframe integration
            target = min(max(self._cmd[0], -act.limit_rad), act.limit_rad)
            self._x[12] += min(max((target - self._x[12]) * w, -rl), rl)

    def _ground_step(self, dt: float, armed: bool) -> None:
        if self._phase == "ground" and armed:
            self._phase = "takeoff"
        if self._phase != "takeoff":
            self._run_accel = 0.0
            return
        a = self.options.takeoff_accel_m_s2
        v_trim = self.trim.airspeed_m_s
        v_new = min(self._ground_speed + a * dt, v_trim)
        dist = 0.5 * (self._ground_speed + v_new) * dt
        psi = self.options.heading_rad
        self._x[9] += dist * math.cos(psi)
        self._x[10] += dist * math.sin(psi)
        self._ground_speed = v_new
        self._run_accel = a
        if v_new >= v_trim - _TOL:
            north, east, elev = self._x[9], self._x[10], self._x[12]
            self._x = [*self.trim.state, elev]
            self._x[8], self._x[9], self._x[10] = psi, north, east
            self._phase = "flight"
            self._run_accel = 0.0
        else:
            self._set_ground_state(v_new)

    def _set_ground_state(self, speed: float) -> None:
        th = self.trim.alpha_rad
        x = self._x
        x[0], x[1], x[2] = speed * math.cos(th), 0.0, speed * math.sin(th)
        x[3] = x[4] = x[5] = x[6] = 0.0
        x[7], x[8], x[11] = th, self.options.heading_rad, self._home_alt_m
        self._ground_speed = speed

    def _specific_force(self) -> tuple[float, float, float]:
        x = self._x
        u, v, w, p, q, r, phi, th = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
        if self._phase != "flight":  # kinematic: acceleration along the heading, gravity
            rot = _dcm(phi, th, x[8])
            a = self._run_accel
            f_ned = (a * math.cos(x[8]), a * math.sin(x[8]), -G0)
            return (sum(rot[i][0] * f_ned[i] for i in range(3)),
                    sum(rot[i][1] * f_ned[i] for i in range(3)),
                    sum(rot[i][2] * f_ned[i] for i in range(3)))
        d = self._derivative_now()
        sth, cth, sph, cph = math.sin(th), math.cos(th), math.sin(phi), math.cos(phi)
        return (d[0] - (r * v - q * w) + G0 * sth, d[1] - (p * w - r * u) - G0 * sph * cth,
                d[2] - (q * u - p * v) - G0 * cph * cth)

    def _observe(self) -> PhysicsState:
        x, g = self._x, self._gust
        phi, th, psi = x[6], x[7], x[8]
        rot = _dcm(phi, th, psi)
        u, v, w = x[0], x[1], x[2]
        vel = tuple(rot[i][0] * u + rot[i][1] * v + rot[i][2] * w for i in range(3))
        ua, va, wa = u - g[0], v - g[1], w - g[2]
        tas = math.sqrt(ua * ua + va * va + wa * wa)
        alpha = math.atan2(wa, ua) if tas > 0.0 else 0.0
        atm = isa(x[11])
        mf = self.options.mag_field_ned_gauss
        mag = tuple(rot[0][j] * mf[0] + rot[1][j] * mf[1] + rot[2][j] * mf[2] for j in range(3))
        acc = self._specific_force()
        vals = [acc[0], acc[1], acc[2], x[3], x[4], x[5], mag[0], mag[1], mag[2],
                atm.pressure_pa, 0.5 * atm.density_kg_m3 * tas * tas,
                atm.temperature_k - 273.15, tas, x[9], x[10], self._home_alt_m - x[11],
                vel[0], vel[1], vel[2]]
        if self._sigma is not None:
            n = self._rng.standard_normal(19).tolist()
            vals = [a + s * e for a, s, e in zip(vals, self._sigma, n, strict=True)]
        return PhysicsState(
            self._t, self._phase, (vals[3], vals[4], vals[5]), (vals[0], vals[1], vals[2]),
            (vals[16], vals[17], vals[18]), (vals[13], vals[14], vals[15]),
            (phi, th, psi), euler_to_quaternion(phi, th, psi), x[11], max(vals[12], 0.0),
            vals[9], vals[10], vals[11], _pressure_altitude_m(vals[9]),
            (vals[6], vals[7], vals[8]), alpha)


def _pressure_altitude_m(pressure_pa: float) -> float:
    """ISA pressure altitude [m] of a static pressure [Pa]."""
    ratio = max(pressure_pa, 1.0) / 101325.0
    return float(288.15 / 0.0065 * (1.0 - ratio ** (0.0065 * 287.05287 / G0)))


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
