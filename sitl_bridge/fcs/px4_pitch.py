"""PX4-style fixed-wing pitch loop: attitude loop (FW_P_TC, rate limits) and rate loop
(FW_PR_P/I/D/FF/IMAX) with airspeed scaling, in PX4's units and semantics
(../shared/notes/px4-sitl.md, "Fixed-wing pitch control").

One call of :func:`px4_pitch_step` is one controller update:

- **Setpoint** (by mode): MANUAL: u = −stick · FW_MAN_P_SC + TRIM_PITCH · s². STABILIZED:
  θ_sp = −stick · FW_MAN_P_MAX + FW_PSP_OFF (stick positive = forward = nose down, as
  MANUAL_CONTROL.x / 1000).
- **Attitude loop**: e = θ_sp − θ; θ̇_sp = e / FW_P_TC; q_sp = cos φ · θ̇_sp + cos θ sin φ · ψ̇_sp,
  clamped to [−FW_P_RMAX_NEG, +FW_P_RMAX_POS].
- **Airspeed scaling** s = FW_AIRSPD_TRIM / max(airspeed, FW_AIRSPD_STALL) (s = 1 with
  FW_ARSP_SCALE_EN = 0).
- **Rate loop** τ = P (q_sp − q) + I − D q̇ + (FF / s) q_sp, with the integrator *before* this
  update (PX4's RateControl updates it after computing the output):
  I ← clamp(I + k · FW_PR_I · (q_sp − q) · dt, ±FW_PR_IMAX), k = max(0, 1 − (err / 400°/s)²),
  not updated while this update's output is saturated in the error's direction (PX4 freezes
  it in the direction the allocator reports saturated).
  q̇ is the backward difference of the measured rate (PX4 uses the filtered angular
  acceleration; its 30-Hz filter is above this loop's Nyquist frequency and is not modelled).
- **Output** u = GC · τ · s² + trim, trim = TRIM_PITCH · s² + FW_DTRIM_P_VMIN/VMAX interpolated
  over airspeed (FW_AIRSPD_MIN → TRIM → MAX), clamped to [−1, 1]: the pitch torque setpoint,
  positive nose up, which the plane's allocator sends to the elevator.

Gain compression (FW_GC_EN, FW_GC_GAIN_MIN): the notes name it (it lowers GC toward
FW_GC_GAIN_MIN on a detected oscillation) but give no detector law, so GC is an input here,
1 by default, never lowered by the model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

__all__ = ["Px4Mode", "Px4PitchGains", "Px4PitchState", "Px4PitchInputs", "Px4PitchOutput",
           "px4_pitch_step", "airspeed_scaling", "pitch_trim", "I_FACTOR_RATE_RAD_S"]

I_FACTOR_RATE_RAD_S = math.radians(400.0)
"""Rate error at which the integrator stops growing (PX4's i_factor)."""


class Px4Mode(Enum):
    """PX4 main modes the surrogate flies (custom_mode = value << 16)."""

    MANUAL = 1
    STABILIZED = 7


@dataclass(frozen=True)
class Px4PitchGains:
    """The pitch-loop parameters, in PX4's units (each field: the parameter it is).

    p_tc_s FW_P_TC [s]; rmax_pos_deg_s / rmax_neg_deg_s FW_P_RMAX_POS / _NEG [deg/s];
    kp, ki, kd, kff FW_PR_P/I/D/FF; imax FW_PR_IMAX; airspd_trim/stall/min/max_m_s
    FW_AIRSPD_TRIM/STALL/MIN/MAX; scale_en FW_ARSP_SCALE_EN; trim_pitch TRIM_PITCH;
    dtrim_p_vmin / dtrim_p_vmax FW_DTRIM_P_VMIN / _VMAX; man_p_max_deg FW_MAN_P_MAX;
    psp_off_deg FW_PSP_OFF [deg]; man_p_sc FW_MAN_P_SC.
    """

    p_tc_s: float = 0.4
    rmax_pos_deg_s: float = 60.0
    rmax_neg_deg_s: float = 60.0
    kp: float = 0.08
    ki: float = 0.1
    kd: float = 0.0
    kff: float = 0.5
    imax: float = 0.4
    airspd_trim_m_s: float = 15.0
    airspd_stall_m_s: float = 7.0
    airspd_min_m_s: float = 10.0
    airspd_max_m_s: float = 20.0
    scale_en: bool = True
    trim_pitch: float = 0.0
    dtrim_p_vmin: float = 0.0
    dtrim_p_vmax: float = 0.0
    man_p_max_deg: float = 30.0
    psp_off_deg: float = 0.0
    man_p_sc: float = 1.0


@dataclass(frozen=True)
class Px4PitchState:
    """Rate-loop memory: integrator [torque], last measured rate [rad/s] (for q̇)."""

    integrator: float = 0.0
    q_prev_rad_s: float = 0.0
    started: bool = False


@dataclass(frozen=True)
class Px4PitchInputs:
    """One update's inputs: mode; pitch stick −1…1 (positive forward = nose down); attitude
    [rad]; pitch rate [rad/s]; calibrated airspeed [m/s]; yaw-rate setpoint [rad/s]; gain
    compression factor."""

    mode: Px4Mode
    stick: float
    pitch_rad: float
    roll_rad: float
    q_rad_s: float
    airspeed_m_s: float
    yaw_rate_sp_rad_s: float = 0.0
    gain_compression: float = 1.0


@dataclass(frozen=True)
class Px4PitchOutput:
    """Torque setpoint u (−1…1, positive nose up), next state, and the terms: pitch setpoint
    [rad], rate setpoint [rad/s], scaling s, trim, and τ's P/I/D/FF parts."""

    elevator: float
    state: Px4PitchState
    pitch_sp_rad: float
    rate_sp_rad_s: float
    scaling: float
    trim: float
    p: float
    i: float
    d: float
    ff: float


def airspeed_scaling(airspeed_m_s: float, g: Px4PitchGains) -> float:
    """FW_AIRSPD_TRIM / max(airspeed, FW_AIRSPD_STALL), or 1 with scaling disabled."""
    if not g.scale_en:
        return 1.0
    return g.airspd_trim_m_s / max(airspeed_m_s, g.airspd_stall_m_s)


def _interpolate(x: float, x0: float, x1: float, y0: float, y1: float) -> float:
    if x1 <= x0:
        return y1 if x >= x1 else y0
    w = min(1.0, max(0.0, (x - x0) / (x1 - x0)))
    return y0 + w * (y1 - y0)


def pitch_trim(airspeed_m_s: float, s: float, g: Px4PitchGains) -> float:
    """TRIM_PITCH · s² + the FW_DTRIM_P_VMIN/VMAX interpolation over airspeed."""
    trim = g.trim_pitch * s * s
    if airspeed_m_s < g.airspd_trim_m_s:
        return trim + _interpolate(airspeed_m_s, g.airspd_min_m_s, g.airspd_trim_m_s,
                                   g.dtrim_p_vmin, 0.0)
    return trim + _interpolate(airspeed_m_s, g.airspd_trim_m_s, g.airspd_max_m_s, 0.0,
                               g.dtrim_p_vmax)


def _rate_setpoint(theta_sp: float, inp: Px4PitchInputs, g: Px4PitchGains) -> float:
    theta_dot_sp = (theta_sp - inp.pitch_rad) / max(g.p_tc_s, 1e-3)
    q_sp = (math.cos(inp.roll_rad) * theta_dot_sp
            + math.cos(inp.pitch_rad) * math.sin(inp.roll_rad) * inp.yaw_rate_sp_rad_s)
    return min(math.radians(g.rmax_pos_deg_s), max(-math.radians(g.rmax_neg_deg_s), q_sp))


def px4_pitch_step(inp: Px4PitchInputs, state: Px4PitchState, g: Px4PitchGains,
                   dt_s: float) -> Px4PitchOutput:
    """One update of the pitch controller (see the module docstring for the law).

    Parameters
    ----------
    inp : this update's measurements, stick and mode.
    state : the controller memory from the previous update.
    g : the parameters.
    dt_s : update period [s].
    """
    if not dt_s > 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    stick = min(1.0, max(-1.0, inp.stick))
    s = airspeed_scaling(inp.airspeed_m_s, g)
    trim = pitch_trim(inp.airspeed_m_s, s, g)
    if inp.mode is Px4Mode.MANUAL:
        u = min(1.0, max(-1.0, -stick * g.man_p_sc + g.trim_pitch * s * s))
        return Px4PitchOutput(u, Px4PitchState(state.integrator, inp.q_rad_s, True), math.nan,
                              math.nan, s, trim, 0.0, state.integrator, 0.0, 0.0)
    theta_sp = -stick * math.radians(g.man_p_max_deg) + math.radians(g.psp_off_deg)
    q_sp = _rate_setpoint(theta_sp, inp, g)
    err = q_sp - inp.q_rad_s
    q_dot = (inp.q_rad_s - state.q_prev_rad_s) / dt_s if state.started else 0.0
    p, d, ff = g.kp * err, -g.kd * q_dot, g.kff / s * q_sp
    tau = p + state.integrator + d + ff
    u = min(1.0, max(-1.0, inp.gain_compression * tau * s * s + trim))
    k = max(0.0, 1.0 - (err / I_FACTOR_RATE_RAD_S) ** 2)
    integ = min(g.imax, max(-g.imax, state.integrator + k * g.ki * err * dt_s))
    if (u >= 1.0 and err > 0.0) or (u <= -1.0 and err < 0.0):  # saturated that way: frozen
        integ = state.integrator
    return Px4PitchOutput(u, Px4PitchState(integ, inp.q_rad_s, True), theta_sp, q_sp, s, trim,
                          p, state.integrator, d, ff)
