"""The ArduPlane personality: its parameter table and the in-simulation pitch autopilot.

Names, MAVLink types and semantics are ArduPlane 4.x's (../shared/notes/ardupilot-sitl.md).
Bounds in the table are documentation (ArduPilot accepts any value and does not clamp). The
defaults are ArduPilot's (as remembered, not read in its source: PTCH_RATE_I 0.15, FF 0.345,
IMAX 0.666, FLTT 3, FLTD 12, TCONST 0.5) except the rows marked "Ultra Stick 120": PTCH_RATE_P
0.15 (ArduPilot's SITL plane.parm value; the firmware default is 0.04), PTCH_RATE_D 0.005
(plane.parm 0.0073, firmware 0), and the airframe rows, set for the paper's
condition (80 ft/s, 1000 ft: EAS 24.0 m/s, trim θ 2.33°), as an owner's parameter file would.
SERVO2_TRIM stays 1500 (the linkage's neutral): the trim elevator (−3.74°, servo 1560 µs through
the surrogate's ±400 µs = ±25° linkage) is held by the rate integrator, which starts there. A
SERVO2_TRIM away from mid-range makes the servo gain differ above and below trim (ArduPilot
scales by MAX−TRIM and TRIM−MIN): the loop is then not linear about trim.
"""

from __future__ import annotations

import math
from typing import Any

from sitl_bridge.fcs.arduplane_pitch import (
    FULL_SURFACE_DEG,
    ArduPitchGains,
    ArduPitchInputs,
    ArduPitchState,
    ArduPlaneMode,
    arduplane_pitch_step,
)
from sitl_bridge.fcs.controller_lti import DiscreteController, arduplane_fbwa_model
from sitl_bridge.params import ParamSpec, ParamType
from sitl_bridge.personalities.common import (
    STICK_FULL_RAD,
    Personality,
    PitchAutopilot,
    delta_of_pwm,
    equivalent_airspeed,
    pwm_of_delta,
)

__all__ = ["ARDUPLANE", "ARDUPLANE_TABLE", "ARDUPLANE_MODES", "ArduPlanePitch", "LINKAGE_US",
           "gains_of"]

LINKAGE_US = 400.0
"""Servo offset from 1500 µs giving the full 25° elevator throw (SERVO2 1100–1900)."""

_F, _I8, _I16 = ParamType.REAL32, ParamType.INT8, ParamType.INT16


def _p(name: str, ptype: ParamType, default: float, lo: float, hi: float, unit: str,
       text: str) -> ParamSpec:
    return ParamSpec(name, ptype, float(default), float(lo), float(hi), unit, text)


_US = "Ultra Stick 120"
_PITCH: tuple[ParamSpec, ...] = (
    _p("PTCH2SRV_TCONST", _F, 0.5, 0.4, 1.0, "s", "pitch angle loop time constant"),
    _p("PTCH2SRV_RMAX_UP", _I16, 0, 0, 100, "deg/s", "max pitch-up rate demand (0 = none)"),
    _p("PTCH2SRV_RMAX_DN", _I16, 0, 0, 100, "deg/s", "max pitch-down rate demand (0 = none)"),
    _p("PTCH2SRV_RLL", _F, 1.0, 0.7, 1.5, "", "roll compensation of the pitch demand"),
    _p("PTCH_RATE_P", _F, 0.15, 0.08, 0.35, "", f"pitch rate P (on s^2 x rate error; {_US})"),
    _p("PTCH_RATE_I", _F, 0.15, 0.01, 0.6, "", "pitch rate I"),
    _p("PTCH_RATE_D", _F, 0.005, 0.001, 0.03, "", f"pitch rate D ({_US})"),
    _p("PTCH_RATE_FF", _F, 0.345, 0.0, 3.0, "", "pitch rate feed-forward"),
    _p("PTCH_RATE_IMAX", _F, 0.666, 0.0, 1.0, "", "pitch rate integrator limit"),
    _p("PTCH_RATE_FLTT", _F, 3.0, 1.0, 100.0, "Hz", "pitch rate target filter (0 = off)"),
    _p("PTCH_RATE_FLTE", _F, 0.0, 0.0, 100.0, "Hz", "pitch rate error filter (0 = off)"),
    _p("PTCH_RATE_FLTD", _F, 12.0, 0.0, 100.0, "Hz", "pitch rate D filter (0 = off)"),
    _p("PTCH_RATE_SMAX", _F, 150.0, 0.0, 200.0, "", "slew limit (not modelled by the surrogate)"),
    _p("PTCH_RATE_PDMX", _F, 0.0, 0.0, 1.0, "", "P+D limit (not modelled by the surrogate)"),
    _p("SCALING_SPEED", _F, 24.0, 0.0, 50.0, "m/s", f"speed of unit speed scaler ({_US}: EAS)"),
    _p("AIRSPEED_MIN", _I16, 12, 5, 100, "m/s", f"minimum airspeed ({_US})"),
    _p("AIRSPEED_MAX", _I16, 32, 5, 100, "m/s", f"maximum airspeed ({_US})"),
    _p("PTCH_LIM_MAX_DEG", _F, 25.0, 0.0, 90.0, "deg",
       f"max pitch demand ({_US}: 25, so that the stick in rad is the demand)"),
    _p("PTCH_LIM_MIN_DEG", _F, -25.0, -90.0, 0.0, "deg", "min pitch demand"),
    _p("PTCH_TRIM_DEG", _F, 2.3, -45.0, 45.0, "deg", f"pitch demand offset ({_US}: trim theta)"),
    _p("ACRO_PITCH_RATE", _I16, 180, 10, 500, "deg/s", "ACRO pitch rate at full stick"),
    _p("ACRO_LOCKING", _I8, 0, 0, 2, "", "ACRO attitude locking (surrogate: 0 only)"),
)


def _rc(n: int, lo: int, trim: int, hi: int) -> tuple[ParamSpec, ...]:
    return (_p(f"RC{n}_MIN", _I16, lo, 800, 2200, "us", f"RC{n} minimum PWM"),
            _p(f"RC{n}_TRIM", _I16, trim, 800, 2200, "us", f"RC{n} trim PWM"),
            _p(f"RC{n}_MAX", _I16, hi, 800, 2200, "us", f"RC{n} maximum PWM"),
            _p(f"RC{n}_REVERSED", _I8, 0, 0, 1, "", f"RC{n} reversed"),
            _p(f"RC{n}_DZ", _I16, _DZ[n], 0, 200, "us", f"RC{n} dead zone"))


# ArduPlane's default dead zone is 30 us on the sticks; RC2's is 0 here (Ultra Stick 120
# tuning set-up): a 30-us dead zone swallows a 2-degree excitation (0.08 of the half range)
_DZ = {1: 30, 2: 0, 3: 0, 4: 30}


def _servo(n: int, trim: int, function: int) -> tuple[ParamSpec, ...]:
    return (_p(f"SERVO{n}_MIN", _I16, 1100, 800, 2200, "us", f"servo {n} minimum PWM"),
            _p(f"SERVO{n}_TRIM", _I16, trim, 800, 2200, "us", f"servo {n} trim PWM"),
            _p(f"SERVO{n}_MAX", _I16, 1900, 800, 2200, "us", f"servo {n} maximum PWM"),
            _p(f"SERVO{n}_REVERSED", _I8, 0, 0, 1, "", f"servo {n} reversed"),
            _p(f"SERVO{n}_FUNCTION", _I16, function, -1, 200, "", f"servo {n} function"))


_SYSTEM: tuple[ParamSpec, ...] = (
    _p("SCHED_LOOP_RATE", _I16, 50, 50, 400, "Hz",
       "main loop rate (reboot required: the simulation's FCS rate at start)"),
    _p("RC_OVERRIDE_TIME", _F, 3.0, -1.0, 120.0, "s",
       "RC override timeout (0 = overrides disabled, -1 = never expire)"),
    _p("MAV_GCS_SYSID", _I16, 255, 1, 255, "", "ground station system id (RC override)"),
    _p("SYSID_THISMAV", _I16, 1, 1, 255, "", "this vehicle's MAVLink system id"),
)

ARDUPLANE_TABLE: tuple[ParamSpec, ...] = (
    _PITCH + _rc(1, 1100, 1500, 1900) + _rc(2, 1100, 1500, 1900) + _rc(3, 1100, 1100, 1900)
    + _rc(4, 1100, 1500, 1900) + _servo(1, 1500, 4) + _servo(2, 1500, 19)
    + _servo(3, 1100, 70) + _servo(4, 1500, 21) + _SYSTEM)

ARDUPLANE_MODES: dict[str, int] = {
    "MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6,
    "CRUISE": 7, "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13,
    "GUIDED": 15, "INITIALISING": 16,
}

ARDUPLANE = Personality("arduplane", ARDUPLANE_TABLE, "ardupilot", ARDUPLANE_MODES,
                        ("MANUAL", "ACRO", "FBWA"), "FBWA")

_FIELDS = {"PTCH2SRV_TCONST": "tconst_s", "PTCH2SRV_RMAX_UP": "rmax_up_deg_s",
           "PTCH2SRV_RMAX_DN": "rmax_dn_deg_s", "PTCH2SRV_RLL": "rll", "PTCH_RATE_P": "kp",
           "PTCH_RATE_I": "ki", "PTCH_RATE_D": "kd", "PTCH_RATE_FF": "kff",
           "PTCH_RATE_IMAX": "imax", "PTCH_RATE_FLTT": "fltt_hz", "PTCH_RATE_FLTE": "flte_hz",
           "PTCH_RATE_FLTD": "fltd_hz", "SCALING_SPEED": "scaling_speed_m_s",
           "AIRSPEED_MIN": "airspeed_min_m_s", "AIRSPEED_MAX": "airspeed_max_m_s",
           "PTCH_LIM_MAX_DEG": "pitch_lim_max_deg", "PTCH_LIM_MIN_DEG": "pitch_lim_min_deg",
           "PTCH_TRIM_DEG": "pitch_trim_deg", "ACRO_PITCH_RATE": "acro_pitch_rate_deg_s"}


def gains_of(values: dict[str, float]) -> ArduPitchGains:
    """The pitch-loop gains of a parameter set."""
    return ArduPitchGains(**{field: float(values[name]) for name, field in _FIELDS.items()})


class ArduPlanePitch(PitchAutopilot):
    """ArduPlane's pitch loop flying the surrogate (FBWA, ACRO without locking, MANUAL).

    The stick η [rad] is RC2 as the pilot moves it: normalised ``−η / 25°`` (positive nose up),
    then RC2's dead zone (RC2_DZ over the RC2 half range). The output goes to SERVO2 (TRIM ±
    the MAX/MIN half range, reversed by SERVO2_REVERSED, clamped to MIN..MAX), then through the
    surrogate's linkage (:data:`LINKAGE_US`).
    """

    def __init__(self, delta_trim_rad: float, dt_s: float,
                 values: dict[str, float] | None = None, mode: str | None = None) -> None:
        self._state = ArduPitchState()
        super().__init__(ARDUPLANE, delta_trim_rad, dt_s, values, mode)

    def _on_params(self) -> None:
        self._gains = gains_of(self.values)

    def _retrim(self) -> None:
        self._gains = gains_of(self.values)
        n = self.norm_of_pwm(pwm_of_delta(self.delta_trim_rad, LINKAGE_US))
        i0 = max(-self._gains.imax, min(self._gains.imax, math.radians(n * FULL_SURFACE_DEG)))
        self._state = ArduPitchState(integrator=i0, last_out_deg=n * FULL_SURFACE_DEG)
        self.last_elevator = n

    @property
    def gains(self) -> ArduPitchGains:
        """The current pitch-loop gains."""
        return self._gains

    @property
    def state(self) -> ArduPitchState:
        """The controller memory."""
        return self._state

    def stick_norm(self, eta_rad: float) -> float:
        """RC2 as ArduPilot reads it (−1…1, nose up positive, after the dead zone)."""
        v = self.values
        n = max(-1.0, min(1.0, -eta_rad / STICK_FULL_RAD))
        half = v["RC2_MAX"] - v["RC2_TRIM"] if n >= 0 else v["RC2_TRIM"] - v["RC2_MIN"]
        dz = v["RC2_DZ"] / half if half > 0 else 0.0
        if abs(n) <= dz:
            return 0.0
        return math.copysign((abs(n) - dz) / (1.0 - dz), n) if dz < 1.0 else 0.0

    def pwm_of_norm(self, n: float) -> float:
        """SERVO2 pulse [µs] of the normalised output (before rounding)."""
        v = self.values
        n = -n if v["SERVO2_REVERSED"] else n
        trim = v["SERVO2_TRIM"]
        pwm = trim + n * (v["SERVO2_MAX"] - trim if n >= 0 else trim - v["SERVO2_MIN"])
        return min(v["SERVO2_MAX"], max(v["SERVO2_MIN"], pwm))

    def norm_of_pwm(self, pwm: float) -> float:
        """Inverse of :meth:`pwm_of_norm` within the servo range."""
        v = self.values
        trim = v["SERVO2_TRIM"]
        span = v["SERVO2_MAX"] - trim if pwm >= trim else trim - v["SERVO2_MIN"]
        n = (pwm - trim) / span if span > 0 else 0.0
        n = max(-1.0, min(1.0, n))
        return -n if v["SERVO2_REVERSED"] else n

    def command(self, sample: Any, eta_rad: float) -> float:
        eas, eas2tas = equivalent_airspeed(sample.airspeed_m_s, sample.altitude_m)
        out = arduplane_pitch_step(
            ArduPitchInputs(ArduPlaneMode[self.mode], self.stick_norm(eta_rad), sample.pitch_rad,
                            sample.roll_rad, sample.q_rad_s, eas, eas2tas),
            self._state, self._gains, self.dt_s)
        self._state = out.state
        self.last_elevator = out.elevator
        self.pitch_command_rad = math.radians(out.pitch_demand_deg)
        return delta_of_pwm(self.pwm_of_norm(out.elevator), LINKAGE_US)

    def elevator_pwm(self) -> int:
        return int(round(self.pwm_of_norm(self.last_elevator)))

    def linear_model(self, airspeed_m_s: float, altitude_m: float) -> DiscreteController:
        """FBWA model; output scaled to the elevator command [rad] through SERVO2 and the
        linkage (the SERVO2 half range above trim is used: small signals)."""
        from dataclasses import replace

        eas, eas2tas = equivalent_airspeed(airspeed_m_s, altitude_m)
        model = arduplane_fbwa_model(self._gains, eas, self.dt_s, eas2tas)
        v = self.values
        sign = -1.0 if v["SERVO2_REVERSED"] else 1.0
        k = -sign * (v["SERVO2_MAX"] - v["SERVO2_TRIM"]) / LINKAGE_US * STICK_FULL_RAD
        return replace(model, c=model.c * k, d=model.d * k)
