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

Departure: when the airframe leaves the model's envelope (|α| > 90°, airspeed below 0.2 × trim,
a non-finite state: :func:`sitl_bridge.sim.departure_reason`; or |θ| > 88°, where the Euler-angle
kinematics of the rigid body are singular) it is put back in trimmed flight
where it was, heading kept, and the event is counted (:attr:`AirframeDriver.departures`,
:attr:`AirframeDriver.last_departure`) for the servers to report: the tables mean nothing
there, and the firmware's clock must go on.

:class:`PhysicsState` carries everything either protocol needs (body rates, specific force,
NED velocity, Euler angles and quaternion, position from home, true airspeed, static and
dynamic pressure, temperature, pressure altitude, magnetometer from a fixed earth field).
Pure: no sockets, clocks, files or printing; all randomness from ``numpy.random.SeedSequence``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from sitl_bridge.config import SimConfig
from sitl_bridge.fcs.actuator import ActuatorSpec, TransportDelay, actuator_rate
from sitl_bridge.fcs.turbulence import DrydenTurbulence
from sitl_bridge.firmware import _compiled
from sitl_bridge.firmware.signals import (
    PX4_MIN_NOISE,
    NoiseSpec,
    PhysicsState,
    SurfaceCommand,
    euler_to_quaternion,
    project_noise,
    surfaces_from_normalized,
)
from sitl_bridge.model._jit import FastPlant, make_fast_plant
from sitl_bridge.model.atmosphere import G0, isa
from sitl_bridge.model.integration import rk4_step
from sitl_bridge.model.plant import Plant, TrimResult

__all__ = ["AirframeDriver", "DriverOptions", "NoiseSpec", "PhysicsState", "SurfaceCommand",
           "StartMode", "DEFAULT_MAG_FIELD_NED_GAUSS", "PX4_MIN_NOISE", "euler_to_quaternion",
           "project_noise", "surfaces_from_normalized"]

StartMode = Literal["air", "ground"]
START_MODES: tuple[str, ...] = ("air", "ground")
#: Earth magnetic field [gauss] in NED, roughly the World Magnetic Model near PX4's default home
#: (Zurich: 0.48 G, inclination 63°, declination 2.5°).
DEFAULT_MAG_FIELD_NED_GAUSS: tuple[float, float, float] = (0.2143, 0.0094, 0.4285)
_TOL = 1e-12
_PITCH_LIMIT_RAD = math.radians(88.0)
_TWO_PI = 2.0 * math.pi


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
        cfg, opts = self.config, self.options
        self.plant: Plant = default_plant(cfg.prop_advance_ratio) if plant is None else plant
        if trim is None:
            trim = (default_trim(cfg.airspeed_m_s, cfg.altitude_m, cfg.prop_advance_ratio)
                    if plant is None else self.plant.trim(cfg.airspeed_m_s, cfg.altitude_m))
        self.trim = trim
        self._act = ActuatorSpec(cfg.actuator_tau_s, cfg.transport_delay_s,
                                 cfg.elevator_limit_rad, cfg.elevator_rate_limit_rad_s)
        self._fast: FastPlant | None = (make_fast_plant(self.plant, self._act)
                                        if opts.fast is None or opts.fast else None)
        if opts.fast and self._fast is None:
            raise ValueError("fast=True needs numba and the default UltraStick120 plant")
        n_sub = max(1, math.ceil(opts.step_s * cfg.integration_rate_hz - 1e-9))
        self._sub_rate_hz = n_sub / opts.step_s
        self._w_surface = 1.0 - math.exp(-opts.step_s / cfg.actuator_tau_s)
        self._w_throttle = (1.0 if cfg.throttle_lag_s <= 0.0
                            else 1.0 - math.exp(-opts.step_s / cfg.throttle_lag_s))
        self._mag = np.array(opts.mag_field_ned_gauss, dtype=np.float64)
        self._out = np.zeros(_compiled.OUT_SIZE)
        self._u3 = np.zeros(3)
        self._gust = np.zeros(6)
        noise = opts.noise
        self._sigma = (np.array(noise.values(), dtype=np.float64)
                       if noise is not None and noise.any else None)
        self.reset()

    # ----------------------------------------------------------------- public API
    def reset(self) -> None:
        """Back to the start (time 0, same seed: a restarted firmware sees the same run)."""
        opts, trim, cfg = self.options, self.trim, self.config
        noise_ss, turb_ss = np.random.SeedSequence(opts.seed).spawn(2)
        self._rng = np.random.default_rng(noise_ss)
        self._turb = None
        if cfg.turbulence_w20_m_s > 0.0:
            span = float(getattr(getattr(self.plant, "geometry", None), "span_m", 1.9))
            self._turb = DrydenTurbulence(cfg.turbulence_w20_m_s, cfg.altitude_m,
                                          cfg.airspeed_m_s, span, opts.step_s,
                                          np.random.default_rng(turb_ss))
        self._gust[:] = 0.0
        self._x = np.array([*trim.state, trim.delta_trim_rad], dtype=np.float64)
        self._x[8], self._x[9], self._x[10] = opts.heading_rad, 0.0, 0.0
        self._home_alt_m = trim.altitude_m
        de0, da0, dr0 = trim.inputs[0], trim.inputs[1], trim.inputs[2]
        self._delays = [TransportDelay(cfg.transport_delay_s, v) for v in (de0, da0, dr0)]
        self._cmd = [de0, da0, dr0]
        self._surf = (da0, dr0, trim.throttle)  # aileron, rudder [rad], throttle (also in _u3)
        self._u3[:] = self._surf
        self._t = 0.0
        self._phase = "flight" if opts.start == "air" else "ground"
        self._ground_speed = self._run_accel = 0.0
        self.departures = 0
        self.last_departure: str | None = None
        if self._phase == "ground":
            self._surf = (da0, dr0, 0.0)
            self._u3[2] = 0.0
            self._set_ground_state(0.0)
        self._state = self._observe(flying=self._phase == "flight")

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
        return tuple(self._x.tolist())

    @property
    def surfaces_rad(self) -> tuple[float, float, float, float]:
        """Actual elevator, aileron, rudder [rad] and throttle after the actuators."""
        return (float(self._x[12]), *self._surf)

    def step(self, command: SurfaceCommand) -> PhysicsState:
        """Advance one physics step with ``command`` issued now; return the new state."""
        dt = self.options.step_s
        t = self._t
        cmd = self._cmd
        de, da, dr = self._delays
        de.push(t, command.elevator_rad)
        da.push(t, command.aileron_rad)
        dr.push(t, command.rudder_rad)
        cmd[0], cmd[1], cmd[2] = de.update(t), da.update(t), dr.update(t)
        thr_cmd = min(max(command.throttle, 0.0), 1.0)
        flying = self._phase == "flight"
        if flying and self._fast is not None:
            _compiled.step_observe(self._fast, self._x, dt, self._sub_rate_hz, cmd[0], self._u3,
                                   self._gust, self._mag, self._home_alt_m, self._out)
        elif flying:
            self._fly_pure(dt)
        else:
            self._ground_step(dt, command.armed)
        self._advance_surfaces(dt, thr_cmd)
        self._t = t + dt
        if self._turb is not None and self._phase == "flight":
            self._gust[:] = self._turb.step()
        fresh = flying and self._fast is not None and self._turb is None
        if flying and self._departed(fresh):
            fresh = False
        self._state = self._observe(flying=self._phase == "flight", computed=fresh)
        return self._state

    # ----------------------------------------------------------------- internals
    def _departed(self, fresh: bool) -> bool:
        """Outside the model's envelope (see :func:`sitl_bridge.sim.departure_reason`)? Then
        back to trimmed flight where it was (heading kept), counted in :attr:`departures`.

        ``fresh``: the compiled output vector holds this state's air data, so the common case
        (well inside the envelope, finite) is decided from it without the full check."""
        from sitl_bridge.sim import ALPHA_ENVELOPE_RAD, MIN_AIRSPEED_FRACTION, departure_reason

        x = self._x
        if fresh:
            out = self._out
            tas, alpha, th = float(out[12]), float(out[19]), float(x[7])
            rates = float(x[3] + x[4] + x[5])  # NaN and inf fail every comparison below
            if (tas >= MIN_AIRSPEED_FRACTION * self.trim.airspeed_m_s
                    and ALPHA_ENVELOPE_RAD[0] <= alpha <= ALPHA_ENVELOPE_RAD[1]
                    and -_PITCH_LIMIT_RAD <= th <= _PITCH_LIMIT_RAD and rates - rates == 0.0):
                return False
        reason = departure_reason(x.tolist(), self._gust.tolist(), self.trim.airspeed_m_s)
        if reason is None and abs(x[7]) > _PITCH_LIMIT_RAD:
            reason = (f"pitch {math.degrees(x[7]):.1f} deg beyond ±"
                      f"{math.degrees(_PITCH_LIMIT_RAD):g} deg (Euler-angle kinematics)")
        if reason is None:
            return False
        self.departures += 1
        self.last_departure = f"t = {self._t:.3f} s: {reason}"
        north, east, psi = (float(v) if math.isfinite(v) else 0.0 for v in (x[9], x[10], x[8]))
        x[:12] = self.trim.state
        x[8], x[9], x[10], x[12] = psi, north, east, self.trim.delta_trim_rad
        return True

    def _fly_pure(self, dt: float) -> None:
        h = 1.0 / self._sub_rate_hz
        x = self._x.tolist()
        t = 0.0
        while t < dt - 1e-9:
            step = min(h, dt - t)
            x = rk4_step(self._deriv, t, x, step)
            t += step
        self._x[:] = x

    def _deriv(self, _t: float, x: Sequence[float]) -> list[float]:
        u3 = self._u3
        d = self.plant.derivatives(x, (x[12], float(u3[0]), float(u3[1]), float(u3[2])),
                                   tuple(self._gust.tolist()))
        d.append(actuator_rate(x[12], self._cmd[0], self._act))
        return d

    def _advance_surfaces(self, dt: float, thr_cmd: float) -> None:
        """Aileron and rudder lags (exact over the step, then rate-limited), the throttle lag,
        and the elevator lag while it is not integrated with the airframe (ground phases)."""
        act, w = self._act, self._w_surface
        rl, lim = act.rate_limit_rad_s * dt, act.limit_rad
        u3, cmd = self._u3, self._cmd
        da, dr, thr = self._surf
        c = cmd[1]
        m = ((lim if c > lim else (-lim if c < -lim else c)) - da) * w
        da += rl if m > rl else (-rl if m < -rl else m)
        c = cmd[2]
        m = ((lim if c > lim else (-lim if c < -lim else c)) - dr) * w
        dr += rl if m > rl else (-rl if m < -rl else m)
        thr += (thr_cmd - thr) * self._w_throttle
        self._surf = (da, dr, thr)
        u3[0], u3[1], u3[2] = da, dr, thr
        if self._phase != "flight":
            target = min(max(cmd[0], -lim), lim)
            self._x[12] += min(max((target - self._x[12]) * w, -rl), rl)

    def _ground_step(self, dt: float, armed: bool) -> None:
        if self._phase == "ground" and armed:
            self._phase = "takeoff"
        if self._phase != "takeoff":
            self._run_accel = 0.0
            return
        a, psi = self.options.takeoff_accel_m_s2, self.options.heading_rad
        v_trim = self.trim.airspeed_m_s
        v_new = min(self._ground_speed + a * dt, v_trim)
        dist = 0.5 * (self._ground_speed + v_new) * dt
        north, east = self._x[9] + dist * math.cos(psi), self._x[10] + dist * math.sin(psi)
        self._run_accel = a
        if v_new >= v_trim - _TOL:  # released: the trimmed state, where the run ended
            elev = self._x[12]
            self._x[:12] = self.trim.state
            self._x[8], self._x[9], self._x[10], self._x[12] = psi, north, east, elev
            self._phase = "flight"
            self._run_accel = 0.0
        else:
            self._set_ground_state(v_new)
            self._x[9], self._x[10] = north, east

    def _set_ground_state(self, speed: float) -> None:
        th = self.trim.alpha_rad
        x = self._x
        x[0], x[1], x[2] = speed * math.cos(th), 0.0, speed * math.sin(th)
        x[3] = x[4] = x[5] = x[6] = 0.0
        x[7], x[8], x[11] = th, self.options.heading_rad, self._home_alt_m
        self._ground_speed = speed

    def _observe(self, *, flying: bool, computed: bool = False) -> PhysicsState:
        out = self._out
        if not computed:
            if self._fast is not None:
                _compiled.observe(self._fast, self._x, self._cmd[0], self._u3, self._gust,
                                  self._mag, self._home_alt_m, flying, self._run_accel, out)
            else:
                out[:] = self._observe_pure(flying)
        vals = out.copy()
        if self._sigma is not None:
            vals[:19] += self._sigma * self._rng.standard_normal(19)
        v = vals.tolist()
        x = self._x
        return PhysicsState(
            self._t, self._phase, (v[3], v[4], v[5]), (v[0], v[1], v[2]),
            (v[16], v[17], v[18]), (v[13], v[14], v[15]),
            (math.remainder(float(x[6]), _TWO_PI), float(x[7]),
             math.remainder(float(x[8]), _TWO_PI)), (v[20], v[21], v[22], v[23]),
            float(x[11]), max(v[12], 0.0), v[9], v[10], v[11], _pressure_altitude_m(v[9]),
            (v[6], v[7], v[8]), v[19])

    def _observe_pure(self, flying: bool) -> list[float]:
        """The :mod:`~sitl_bridge.firmware._compiled` output vector, in pure Python."""
        x, g = self._x.tolist(), self._gust.tolist()
        phi, th, psi = x[6], x[7], x[8]
        rot = _dcm(phi, th, psi)
        u, v, w, p, q, r = x[0], x[1], x[2], x[3], x[4], x[5]
        if flying:
            d = self._deriv(0.0, x)
            sth, cth, sph, cph = math.sin(th), math.cos(th), math.sin(phi), math.cos(phi)
            acc = [d[0] - (r * v - q * w) + G0 * sth, d[1] - (p * w - r * u) - G0 * sph * cth,
                   d[2] - (q * u - p * v) - G0 * cph * cth]
        else:
            a = self._run_accel
            f_ned = (a * math.cos(psi), a * math.sin(psi), -G0)
            acc = [sum(rot[i][j] * f_ned[i] for i in range(3)) for j in range(3)]
        mf = self.options.mag_field_ned_gauss
        mag = [sum(rot[i][j] * mf[i] for i in range(3)) for j in range(3)]
        ua, va, wa = u - g[0], v - g[1], w - g[2]
        tas = math.sqrt(ua * ua + va * va + wa * wa)
        atm = isa(x[11])
        vel = [rot[i][0] * u + rot[i][1] * v + rot[i][2] * w for i in range(3)]
        return [*acc, p, q, r, *mag, atm.pressure_pa, 0.5 * atm.density_kg_m3 * tas * tas,
                atm.temperature_k - 273.15, tas, x[9], x[10], self._home_alt_m - x[11], *vel,
                math.atan2(wa, ua) if tas > 0.0 else 0.0, *euler_to_quaternion(phi, th, psi)]


def _dcm(phi: float, th: float, psi: float) -> tuple[tuple[float, ...], ...]:
    """Body→NED rotation matrix rows of the 3-2-1 Euler angles."""
    sf, cf, st, ct, ss, cs = (math.sin(phi), math.cos(phi), math.sin(th), math.cos(th),
                              math.sin(psi), math.cos(psi))
    return ((ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss),
            (ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs),
            (-st, sf * ct, cf * ct))


def _pressure_altitude_m(pressure_pa: float) -> float:
    """ISA pressure altitude [m] of a static pressure [Pa]."""
    ratio = max(pressure_pa, 1.0) / 101325.0
    return float(288.15 / 0.0065 * (1.0 - ratio ** (0.0065 * 287.05287 / G0)))
