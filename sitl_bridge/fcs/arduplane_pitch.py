"""ArduPlane-style pitch loop: the FBWA angle loop, the rate PID with feed-forward and the speed
scaler, in ArduPilot's own units and semantics (../shared/notes/ardupilot-sitl.md, "Pitch
controller" and "Modes").

One call of :func:`arduplane_pitch_step` is one scheduler loop (dt = 1/SCHED_LOOP_RATE):

- **Demand** (by mode): MANUAL: output = stick. ACRO (ACRO_LOCKING 0): desired rate = stick ·
  ACRO_PITCH_RATE [deg/s]. FBWA: pitch demand = stick · PTCH_LIM_MAX_DEG (stick > 0) or
  stick · |PTCH_LIM_MIN_DEG| (stick < 0), constrained to the limits, plus PTCH_TRIM_DEG; then the
  angle loop e = demand − θ [deg], desired rate = e / PTCH2SRV_TCONST + the turn term
  cos θ · |g/V · tan φ · sin φ| · PTCH2SRV_RLL [deg/s], clipped to PTCH2SRV_RMAX_UP / −RMAX_DN
  when those are non-zero.
- **Speed scaler** s = SCALING_SPEED / EAS clamped to [min(0.5, SCALING_SPEED /
  (2 AIRSPEED_MAX)), max(2, SCALING_SPEED / (0.7 AIRSPEED_MIN))].
- **Rate PID** (AC_PID) on target = s² · rad(desired), measurement = s² · q [rad/s]: target
  low-passed at FLTT, error = target − measurement low-passed at FLTE, its derivative low-passed
  at FLTD (first-order ArduPilot filters, α = dt / (dt + 1/(2π f)); f = 0 means no filter);
  P = KP · err, I += KI · err · dt within ±IMAX (frozen, may only shrink, when |last output|
  ≥ 45 or EAS ≤ 0.5 AIRSPEED_MIN; zeroed when KI = 0), D = KD · derr.
- **Feed-forward** FF = KFF · s · rad(desired) / EAS2TAS.
- **Output** out = deg(FF + P + I + D) clamped to ±45 (full surface = 4500 centidegrees);
  the normalised elevator ``out / 45`` is positive nose up (servo above SERVO2_TRIM).

Not modelled (said so, not silently approximated): the SMAX slew limiter and PDMX (their
defaults never act on small maneuvers), D_FF, the notch filters, ground mode, STAB_PITCH_DOWN and
KFF_THR2PTCH (throttle-dependent pitch offsets; 0 here), ACRO_LOCKING 1/2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

__all__ = ["ArduPlaneMode", "ArduPitchGains", "ArduPitchState", "ArduPitchInputs",
           "ArduPitchOutput", "arduplane_pitch_step", "speed_scaler", "lowpass_alpha",
           "pitch_demand_deg", "FULL_SURFACE_DEG"]

FULL_SURFACE_DEG = 45.0
"""Output full scale: 4500 centidegrees is full elevator."""
_G = 9.80665


class ArduPlaneMode(Enum):
    """Plane modes the surrogate flies, with ArduPlane's custom_mode numbers."""

    MANUAL = 0
    ACRO = 4
    FBWA = 5


@dataclass(frozen=True)
class ArduPitchGains:
    """The pitch-loop parameters, in ArduPilot's units (names: the parameter each one is).

    tconst_s PTCH2SRV_TCONST [s]; rmax_up_deg_s / rmax_dn_deg_s PTCH2SRV_RMAX_UP / _DN [deg/s]
    (0 = no limit); rll PTCH2SRV_RLL; kp, ki, kd, kff PTCH_RATE_P/I/D/FF; imax PTCH_RATE_IMAX
    [output rad]; fltt_hz, flte_hz, fltd_hz PTCH_RATE_FLTT/FLTE/FLTD [Hz] (0 = off);
    scaling_speed_m_s SCALING_SPEED; airspeed_min_m_s / airspeed_max_m_s AIRSPEED_MIN / _MAX;
    pitch_lim_max_deg / pitch_lim_min_deg PTCH_LIM_MAX_DEG / PTCH_LIM_MIN_DEG; pitch_trim_deg
    PTCH_TRIM_DEG; acro_pitch_rate_deg_s ACRO_PITCH_RATE.
    """

    tconst_s: float = 0.5
    rmax_up_deg_s: float = 0.0
    rmax_dn_deg_s: float = 0.0
    rll: float = 1.0
    kp: float = 0.04
    ki: float = 0.15
    kd: float = 0.0
    kff: float = 0.345
    imax: float = 0.666
    fltt_hz: float = 3.0
    flte_hz: float = 0.0
    fltd_hz: float = 12.0
    scaling_speed_m_s: float = 15.0
    airspeed_min_m_s: float = 9.0
    airspeed_max_m_s: float = 22.0
    pitch_lim_max_deg: float = 20.0
    pitch_lim_min_deg: float = -25.0
    pitch_trim_deg: float = 0.0
    acro_pitch_rate_deg_s: float = 180.0


@dataclass(frozen=True)
class ArduPitchState:
    """AC_PID memory: filtered target and error [s² rad/s], filtered derivative [s² rad/s²],
    integrator [output rad], last output [deg]; ``reset`` until the first update."""

    target: float = 0.0
    error: float = 0.0
    derivative: float = 0.0
    integrator: float = 0.0
    last_out_deg: float = 0.0
    reset: bool = True


@dataclass(frozen=True)
class ArduPitchInputs:
    """One loop's inputs: mode; stick normalised −1…1 (positive nose up, after the RC dead
    zone); AHRS pitch and roll [rad]; gyro pitch rate [rad/s]; equivalent airspeed [m/s];
    EAS2TAS ratio."""

    mode: ArduPlaneMode
    stick: float
    pitch_rad: float
    roll_rad: float
    q_rad_s: float
    eas_m_s: float
    eas2tas: float = 1.0


@dataclass(frozen=True)
class ArduPitchOutput:
    """One loop's result: normalised elevator (−1…1, positive nose up), the next state, and the
    terms (pitch demand [deg], desired rate [deg/s], scaler, FF/P/I/D [output rad])."""

    elevator: float
    state: ArduPitchState
    pitch_demand_deg: float
    desired_rate_deg_s: float
    scaler: float
    ff: float
    p: float
    i: float
    d: float


def lowpass_alpha(cutoff_hz: float, dt_s: float) -> float:
    """ArduPilot's first-order low-pass weight dt / (dt + 1/(2π f)); 1 (no filter) for f ≤ 0."""
    if cutoff_hz <= 0.0 or dt_s <= 0.0:
        return 1.0
    return dt_s / (dt_s + 1.0 / (2.0 * math.pi * cutoff_hz))


def speed_scaler(eas_m_s: float, g: ArduPitchGains) -> float:
    """SCALING_SPEED / EAS within [min(0.5, SS/(2 ARSPD_MAX)), max(2, SS/(0.7 ARSPD_MIN))]."""
    lo = min(0.5, g.scaling_speed_m_s / (2.0 * g.airspeed_max_m_s))
    hi = max(2.0, g.scaling_speed_m_s / (0.7 * g.airspeed_min_m_s))
    if eas_m_s <= 0.0:
        return hi
    return min(hi, max(lo, g.scaling_speed_m_s / eas_m_s))


def pitch_demand_deg(stick: float, g: ArduPitchGains) -> float:
    """FBWA pitch demand [deg] of the normalised stick (limits, then PTCH_TRIM_DEG)."""
    raw = stick * g.pitch_lim_max_deg if stick > 0.0 else stick * abs(g.pitch_lim_min_deg)
    return min(g.pitch_lim_max_deg, max(g.pitch_lim_min_deg, raw)) + g.pitch_trim_deg


def _angle_loop_rate_deg_s(demand_deg: float, inp: ArduPitchInputs, g: ArduPitchGains) -> float:
    err_deg = demand_deg - math.degrees(inp.pitch_rad)
    rate = err_deg / max(g.tconst_s, 0.01)
    v = max(inp.eas_m_s * inp.eas2tas, 1.0)
    phi = inp.roll_rad
    rate += math.cos(inp.pitch_rad) * abs(math.degrees(_G / v * math.tan(phi) * math.sin(phi))) \
        * g.rll
    if g.rmax_up_deg_s > 0.0:
        rate = min(rate, g.rmax_up_deg_s)
    if g.rmax_dn_deg_s > 0.0:
        rate = max(rate, -g.rmax_dn_deg_s)
    return rate


def _pid(target: float, measured: float, limit: bool, st: ArduPitchState, g: ArduPitchGains,
         dt: float) -> ArduPitchState:
    """AC_PID update_all + update_i: the new filter and integrator state."""
    if st.reset:
        tf, ef, df = target, target - measured, 0.0
    else:
        tf = st.target + lowpass_alpha(g.fltt_hz, dt) * (target - st.target)
        ef = st.error + lowpass_alpha(g.flte_hz, dt) * ((tf - measured) - st.error)
        deriv = (ef - st.error) / dt
        df = st.derivative + lowpass_alpha(g.fltd_hz, dt) * (deriv - st.derivative)
    integ = st.integrator
    if g.ki == 0.0:
        integ = 0.0
    elif not limit or (integ > 0.0 > ef) or (integ < 0.0 < ef):
        integ = min(g.imax, max(-g.imax, integ + ef * g.ki * dt))
    return ArduPitchState(tf, ef, df, integ, st.last_out_deg, False)


def arduplane_pitch_step(inp: ArduPitchInputs, state: ArduPitchState, g: ArduPitchGains,
                         dt_s: float) -> ArduPitchOutput:
    """One loop of the pitch controller (see the module docstring for the law).

    Parameters
    ----------
    inp : this loop's measurements, stick and mode.
    state : the controller memory from the previous loop.
    g : the parameters.
    dt_s : loop period 1/SCHED_LOOP_RATE [s].
    """
    if not dt_s > 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
    stick = min(1.0, max(-1.0, inp.stick))
    if inp.mode is ArduPlaneMode.MANUAL:
        return ArduPitchOutput(stick, replace(state, reset=True, last_out_deg=stick * 45.0),
                               math.nan, math.nan, math.nan, 0.0, 0.0, state.integrator, 0.0)
    if inp.mode is ArduPlaneMode.ACRO:
        demand = math.nan
        rate_deg = stick * g.acro_pitch_rate_deg_s
    else:
        demand = pitch_demand_deg(stick, g)
        rate_deg = _angle_loop_rate_deg_s(demand, inp, g)
    s = speed_scaler(inp.eas_m_s, g)
    limit = (abs(state.last_out_deg) >= FULL_SURFACE_DEG
             or inp.eas_m_s <= 0.5 * g.airspeed_min_m_s)
    rate_rad = math.radians(rate_deg)
    new = _pid(s * s * rate_rad, s * s * inp.q_rad_s, limit, state, g, dt_s)
    ff = g.kff * s * rate_rad / inp.eas2tas
    p, d = g.kp * new.error, g.kd * new.derivative
    out_deg = min(FULL_SURFACE_DEG, max(-FULL_SURFACE_DEG,
                                        math.degrees(ff + p + new.integrator + d)))
    new = replace(new, last_out_deg=out_deg)
    return ArduPitchOutput(out_deg / FULL_SURFACE_DEG, new, demand, rate_deg, s, ff, p,
                           new.integrator, d)
