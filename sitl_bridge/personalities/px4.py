"""The PX4 personality: its parameter table and the in-simulation pitch autopilot.

Names, types (INT32 or REAL32 only, bytewise on the wire) and semantics are PX4's fixed-wing
ones (../shared/notes/px4-sitl.md). Bounds are documentation (the surrogate does not clamp).
The defaults are PX4's except the rows marked "Ultra Stick 120", set for the paper's
condition (80 ft/s, 1000 ft: CAS ≈ EAS 24.0 m/s, trim θ 2.33°, trim elevator −3.74°, i.e. a
torque setpoint of +0.150 through the surrogate's ±500 µs = ±25° linkage).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from sitl_bridge.fcs.controller_lti import DiscreteController, px4_stabilized_model
from sitl_bridge.fcs.px4_pitch import (
    Px4Mode,
    Px4PitchGains,
    Px4PitchInputs,
    Px4PitchState,
    airspeed_scaling,
    pitch_trim,
    px4_pitch_step,
)
from sitl_bridge.params import ParamSpec, ParamType
from sitl_bridge.personalities.common import (
    STICK_FULL_RAD,
    Personality,
    PitchAutopilot,
    delta_of_pwm,
    equivalent_airspeed,
    pwm_of_delta,
)

__all__ = ["PX4", "PX4_TABLE", "PX4_MODES", "Px4Pitch", "LINKAGE_US", "gains_of",
           "custom_mode"]

LINKAGE_US = 500.0
"""Servo offset from 1500 µs giving the full 25° elevator throw (PWM 1000–2000)."""

_F, _I = ParamType.REAL32, ParamType.INT32
_US = "Ultra Stick 120"


def _p(name: str, ptype: ParamType, default: float, lo: float, hi: float, unit: str,
       text: str) -> ParamSpec:
    return ParamSpec(name, ptype, float(default), float(lo), float(hi), unit, text)


PX4_TABLE: tuple[ParamSpec, ...] = (
    _p("FW_P_TC", _F, 0.4, 0.2, 1.0, "s", "pitch attitude time constant"),
    _p("FW_P_RMAX_POS", _F, 60.0, 0.0, 90.0, "deg/s", "max pitch-up rate setpoint"),
    _p("FW_P_RMAX_NEG", _F, 60.0, 0.0, 90.0, "deg/s", "max pitch-down rate setpoint"),
    _p("FW_PR_P", _F, 0.08, 0.005, 1.0, "", "pitch rate P"),
    _p("FW_PR_I", _F, 0.1, 0.005, 0.5, "", "pitch rate I"),
    _p("FW_PR_D", _F, 0.0, 0.0, 10.0, "", "pitch rate D (on the measured rate's derivative)"),
    _p("FW_PR_FF", _F, 0.5, 0.0, 10.0, "", "pitch rate feed-forward"),
    _p("FW_PR_IMAX", _F, 0.4, 0.0, 1.0, "", "pitch rate integrator limit"),
    _p("FW_AIRSPD_TRIM", _F, 24.0, 0.5, 40.0, "m/s", f"trim airspeed ({_US}: CAS at the paper's"
       " condition)"),
    _p("FW_AIRSPD_STALL", _F, 10.0, 0.5, 40.0, "m/s", f"stall airspeed ({_US})"),
    _p("FW_AIRSPD_MIN", _F, 14.0, 0.5, 40.0, "m/s", f"minimum airspeed ({_US})"),
    _p("FW_AIRSPD_MAX", _F, 32.0, 0.5, 40.0, "m/s", f"maximum airspeed ({_US})"),
    _p("FW_ARSP_SCALE_EN", _I, 1, 0, 1, "", "airspeed scaling of the rate loop"),
    _p("TRIM_PITCH", _F, 0.15, -0.5, 0.5, "", f"pitch trim torque ({_US}: the trim elevator)"),
    _p("FW_DTRIM_P_VMIN", _F, 0.0, -0.5, 0.5, "", "pitch trim increment at FW_AIRSPD_MIN"),
    _p("FW_DTRIM_P_VMAX", _F, 0.0, -0.5, 0.5, "", "pitch trim increment at FW_AIRSPD_MAX"),
    _p("FW_MAN_P_MAX", _F, 25.0, 0.0, 90.0, "deg",
       f"STABILIZED pitch setpoint at full stick ({_US}: 25, the stick in rad is the setpoint)"),
    _p("FW_PSP_OFF", _F, 2.3, -90.0, 90.0, "deg", f"pitch setpoint offset ({_US}: trim theta)"),
    _p("FW_MAN_P_SC", _F, 1.0, 0.0, 1.0, "", "MANUAL pitch stick scale"),
    _p("FW_GC_EN", _I, 1, 0, 1, "", "gain compression (surrogate: reported, gain stays 1)"),
    _p("FW_GC_GAIN_MIN", _F, 0.3, 0.0, 1.0, "", "gain compression floor (not modelled)"),
    _p("RC2_MIN", _F, 1000.0, 800.0, 1500.0, "us", "RC2 minimum PWM"),
    _p("RC2_TRIM", _F, 1500.0, 800.0, 2200.0, "us", "RC2 trim PWM"),
    _p("RC2_MAX", _F, 2000.0, 1500.0, 2200.0, "us", "RC2 maximum PWM"),
    _p("PWM_MAIN_MIN2", _I, 1000, 800, 1400, "us", "main output 2 (elevator) minimum PWM"),
    _p("PWM_MAIN_MAX2", _I, 2000, 1600, 2200, "us", "main output 2 (elevator) maximum PWM"),
    _p("MAV_SYS_ID", _I, 1, 1, 250, "", "this vehicle's MAVLink system id"),
)

#: PX4 main modes (custom_mode = main << 16 | sub << 24).
PX4_MODES: dict[str, int] = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5,
                             "OFFBOARD": 6, "STABILIZED": 7}

PX4 = Personality("px4", PX4_TABLE, "px4", PX4_MODES, ("MANUAL", "STABILIZED"), "STABILIZED")

_FIELDS = {"FW_P_TC": "p_tc_s", "FW_P_RMAX_POS": "rmax_pos_deg_s",
           "FW_P_RMAX_NEG": "rmax_neg_deg_s", "FW_PR_P": "kp", "FW_PR_I": "ki", "FW_PR_D": "kd",
           "FW_PR_FF": "kff", "FW_PR_IMAX": "imax", "FW_AIRSPD_TRIM": "airspd_trim_m_s",
           "FW_AIRSPD_STALL": "airspd_stall_m_s", "FW_AIRSPD_MIN": "airspd_min_m_s",
           "FW_AIRSPD_MAX": "airspd_max_m_s", "TRIM_PITCH": "trim_pitch",
           "FW_DTRIM_P_VMIN": "dtrim_p_vmin", "FW_DTRIM_P_VMAX": "dtrim_p_vmax",
           "FW_MAN_P_MAX": "man_p_max_deg", "FW_PSP_OFF": "psp_off_deg",
           "FW_MAN_P_SC": "man_p_sc"}


def custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT custom_mode of a PX4 main/sub mode."""
    return (main_mode << 16) | (sub_mode << 24)


def gains_of(values: dict[str, float]) -> Px4PitchGains:
    """The pitch-loop gains of a parameter set."""
    fields: dict[str, Any] = {f: float(values[n]) for n, f in _FIELDS.items()}
    return Px4PitchGains(scale_en=bool(values["FW_ARSP_SCALE_EN"]), **fields)


class Px4Pitch(PitchAutopilot):
    """PX4's fixed-wing pitch loop flying the surrogate (STABILIZED, MANUAL).

    The stick η [rad, push positive] is MANUAL_CONTROL.x / 1000 = ``η / 25°``. The torque
    setpoint u drives main output 2: PWM = centre + u · half range of PWM_MAIN_MIN2/MAX2, then
    the surrogate's linkage (:data:`LINKAGE_US`). Disarmed, u = 0 (PX4 zeroes its controls).
    """

    def __init__(self, delta_trim_rad: float, dt_s: float,
                 values: dict[str, float] | None = None, mode: str | None = None) -> None:
        self._state = Px4PitchState()
        super().__init__(PX4, delta_trim_rad, dt_s, values, mode)

    def _on_params(self) -> None:
        self._gains = gains_of(self.values)

    def _retrim(self) -> None:
        self._gains = g = gains_of(self.values)
        u = self.u_of_pwm(pwm_of_delta(self.delta_trim_rad, LINKAGE_US))
        self.last_elevator = u
        # the integrator that holds u at the trim airspeed (s and trim taken at FW_AIRSPD_TRIM)
        s = airspeed_scaling(g.airspd_trim_m_s, g)
        i0 = (u - pitch_trim(g.airspd_trim_m_s, s, g)) / (s * s)
        self._state = Px4PitchState(max(-g.imax, min(g.imax, i0)), 0.0, False)

    @property
    def gains(self) -> Px4PitchGains:
        """The current pitch-loop gains."""
        return self._gains

    @property
    def state(self) -> Px4PitchState:
        """The controller memory."""
        return self._state

    def stick_pitch(self, eta_rad: float) -> float:
        """manual_control_setpoint pitch (−1…1, forward = nose down positive)."""
        return max(-1.0, min(1.0, eta_rad / STICK_FULL_RAD))

    def pwm_of_u(self, u: float) -> float:
        """Main output 2 pulse [µs] of the torque setpoint."""
        lo, hi = self.values["PWM_MAIN_MIN2"], self.values["PWM_MAIN_MAX2"]
        return 0.5 * (lo + hi) + max(-1.0, min(1.0, u)) * 0.5 * (hi - lo)

    def u_of_pwm(self, pwm: float) -> float:
        """Inverse of :meth:`pwm_of_u` within the output range."""
        lo, hi = self.values["PWM_MAIN_MIN2"], self.values["PWM_MAIN_MAX2"]
        return max(-1.0, min(1.0, (pwm - 0.5 * (lo + hi)) / (0.5 * (hi - lo))))

    def command(self, sample: Any, eta_rad: float) -> float:
        eas, _ = equivalent_airspeed(sample.airspeed_m_s, sample.altitude_m)
        out = px4_pitch_step(
            Px4PitchInputs(Px4Mode[self.mode], self.stick_pitch(eta_rad), sample.pitch_rad,
                           sample.roll_rad, sample.q_rad_s, eas),
            self._state, self._gains, self.dt_s)
        self._state = out.state
        self.last_elevator = out.elevator if self.armed else 0.0
        self.pitch_command_rad = out.pitch_sp_rad
        return delta_of_pwm(self.pwm_of_u(self.last_elevator), LINKAGE_US)

    def elevator_pwm(self) -> int:
        return int(round(self.pwm_of_u(self.last_elevator)))

    def linear_model(self, airspeed_m_s: float, altitude_m: float) -> DiscreteController:
        """STABILIZED model; output scaled to the elevator command [rad] (main output 2 and
        the linkage)."""
        eas, _ = equivalent_airspeed(airspeed_m_s, altitude_m)
        model = px4_stabilized_model(self._gains, eas, self.dt_s)
        lo, hi = self.values["PWM_MAIN_MIN2"], self.values["PWM_MAIN_MAX2"]
        k = -0.5 * (hi - lo) / LINKAGE_US * STICK_FULL_RAD
        return replace(model, c=model.c * k, d=model.d * k)
