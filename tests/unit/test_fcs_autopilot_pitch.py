"""The ArduPlane-style and PX4-style pitch loops against elevator outputs computed by hand
from the documented laws (../shared/notes/ardupilot-sitl.md, px4-sitl.md).

Every expected number below was worked out from the formula on paper (the arithmetic is in the
comments), never by calling the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_bridge.fcs.arduplane_pitch import (
    ArduPitchGains,
    ArduPitchInputs,
    ArduPitchState,
    ArduPlaneMode,
    arduplane_pitch_step,
    speed_scaler,
)
from sitl_bridge.fcs.controller_lti import arduplane_fbwa_model, px4_stabilized_model
from sitl_bridge.fcs.px4_pitch import (
    Px4Mode,
    Px4PitchGains,
    Px4PitchInputs,
    Px4PitchState,
    airspeed_scaling,
    pitch_trim,
    px4_pitch_step,
)

DT = 0.02
AP = ArduPitchGains(tconst_s=0.5, kp=0.2, ki=0.1, kd=0.01, kff=0.5, imax=0.666, fltt_hz=0.0,
                    flte_hz=0.0, fltd_hz=0.0, scaling_speed_m_s=15.0, airspeed_min_m_s=10.0,
                    airspeed_max_m_s=30.0, pitch_lim_max_deg=20.0, pitch_lim_min_deg=-25.0)


def _ap_in(stick: float = 0.25, pitch_deg: float = 2.0, q: float = 0.05, eas: float = 20.0,
           mode: ArduPlaneMode = ArduPlaneMode.FBWA) -> ArduPitchInputs:
    return ArduPitchInputs(mode, stick, math.radians(pitch_deg), 0.0, q, eas, 1.02)


# ------------------------------------------------------------------ ArduPlane
def test_arduplane_first_loop_by_hand() -> None:
    # demand = 0.25 * 20 = 5 deg; e = 5 - 2 = 3 deg; desired = 3 / 0.5 = 6 deg/s
    # s = 15 / 20 = 0.75 (inside [0.25, 2.142857]); target = 0.5625 * 0.104719755 = 0.058904862
    # measurement = 0.5625 * 0.05 = 0.028125; err = 0.030779862 (first call: no D)
    # P = 0.2 err = 0.006155972; I = 0.1 * err * 0.02 = 6.155972e-5
    # FF = 0.5 * 0.75 * 0.104719755 / 1.02 = 0.038499910
    # out = deg(0.044717442) = 2.562121 deg -> elevator 2.562121 / 45 = 0.0569360
    out = arduplane_pitch_step(_ap_in(), ArduPitchState(), AP, DT)
    assert out.pitch_demand_deg == pytest.approx(5.0)
    assert out.desired_rate_deg_s == pytest.approx(6.0)
    assert out.scaler == pytest.approx(0.75)
    assert out.p == pytest.approx(0.006155972, rel=1e-6)
    assert out.i == pytest.approx(6.155972e-5, rel=1e-6)
    assert out.ff == pytest.approx(0.038499910, rel=1e-6)
    assert out.d == 0.0
    assert out.elevator == pytest.approx(0.0569360, rel=1e-5)
    assert out.state.last_out_deg == pytest.approx(2.562121, rel=1e-5)


def test_arduplane_filters_and_derivative_by_hand() -> None:
    g = ArduPitchGains(**{**AP.__dict__, "fltt_hz": 3.0, "fltd_hz": 12.0})
    prev = ArduPitchState(target=0.05, error=0.02, derivative=0.1, integrator=0.03,
                          last_out_deg=1.0, reset=False)
    # alpha_T = 0.02 / (0.02 + 1/(2 pi 3)) = 0.2737789; alpha_D (12 Hz) = 0.6012703
    # tf = 0.05 + 0.2737789 (0.058904862 - 0.05) = 0.052437963; ef = tf - 0.028125 = 0.024312963
    # derivative = (0.024312963 - 0.02) / 0.02 = 0.21564817
    # df = 0.1 + 0.6012703 (0.21564817 - 0.1) = 0.16953581
    # I = 0.03 + 0.1 * 0.024312963 * 0.02 = 0.030048626
    # out = deg(0.038499910 + 0.2 * 0.024312963 + 0.030048626 + 0.01 * 0.16953581)
    #     = deg(0.075106) = 4.303285 deg -> elevator 0.0956285
    out = arduplane_pitch_step(_ap_in(), prev, g, DT)
    assert out.state.target == pytest.approx(0.052437963, rel=1e-7)
    assert out.state.error == pytest.approx(0.024312963, rel=1e-7)
    assert out.state.derivative == pytest.approx(0.16953581, rel=1e-6)
    assert out.i == pytest.approx(0.030048626, rel=1e-7)
    assert out.elevator == pytest.approx(0.0956285, rel=1e-5)


def test_arduplane_integrator_limit_and_freeze() -> None:
    g = ArduPitchGains(**{**AP.__dict__, "ki": 50.0})
    near = ArduPitchState(integrator=0.66, reset=False, error=0.0307799, target=0.0589049)
    # 0.66 + 50 * 0.0307799 * 0.02 = 0.6908 > IMAX 0.666: clamped
    assert arduplane_pitch_step(_ap_in(), near, g, DT).i == pytest.approx(0.666)
    # last output at full surface (45 deg): the integrator may not grow ...
    frozen = ArduPitchState(integrator=0.3, last_out_deg=45.0, reset=False, error=0.0307799,
                            target=0.0589049)
    assert arduplane_pitch_step(_ap_in(), frozen, g, DT).i == pytest.approx(0.3)
    # ... but may shrink: q = 0.2 rad/s gives err = 0.0589049 - 0.5625*0.2 = -0.0535951;
    # I = 0.3 + 50 * (-0.0535951) * 0.02 = 0.2464049
    assert arduplane_pitch_step(_ap_in(q=0.2), frozen, g, DT).i == pytest.approx(0.2464049,
                                                                                  rel=1e-6)
    # EAS at or below 0.5 AIRSPEED_MIN (5 m/s) also freezes growth
    slow = ArduPitchState(integrator=0.1, reset=False)
    assert arduplane_pitch_step(_ap_in(eas=5.0), slow, g, DT).i == pytest.approx(0.1)
    # KI = 0 clears the integrator (AC_PID)
    g0 = ArduPitchGains(**{**AP.__dict__, "ki": 0.0})
    assert arduplane_pitch_step(_ap_in(), slow, g0, DT).i == 0.0


def test_arduplane_speed_scaler_clamps() -> None:
    # SS 15, AIRSPEED_MIN 10, MAX 30: lo = min(0.5, 15/60) = 0.25; hi = max(2, 15/7) = 2.142857
    assert speed_scaler(20.0, AP) == pytest.approx(0.75)
    assert speed_scaler(5.0, AP) == pytest.approx(2.142857, rel=1e-6)
    assert speed_scaler(100.0, AP) == pytest.approx(0.25)
    assert speed_scaler(0.0, AP) == pytest.approx(2.142857, rel=1e-6)
    wide = ArduPitchGains(scaling_speed_m_s=15.0, airspeed_min_m_s=20.0, airspeed_max_m_s=10.0)
    # lo = min(0.5, 0.75) = 0.5; hi = max(2, 1.0714) = 2
    assert speed_scaler(100.0, wide) == pytest.approx(0.5)
    assert speed_scaler(1.0, wide) == pytest.approx(2.0)


def test_arduplane_speed_scaler_moves_the_output() -> None:
    # the same demand at EAS 10 (s = 1.5): target = 2.25 * rad(6) = 0.235619449,
    # measurement 2.25 * 0.05 = 0.1125, err = 0.123119449; P = 0.02462389, I = 2.4623890e-4,
    # FF = 0.5 * 1.5 * rad(6) / 1.02 = 0.07699982; sum 0.10186995 rad = 5.836720 deg -> 0.1297049
    out = arduplane_pitch_step(_ap_in(eas=10.0), ArduPitchState(), AP, DT)
    assert out.scaler == pytest.approx(1.5)
    assert out.elevator == pytest.approx(0.1297049, rel=1e-5)


def test_arduplane_limits_acro_manual() -> None:
    # RMAX_UP 4 deg/s clips the 6 deg/s demand
    g = ArduPitchGains(**{**AP.__dict__, "rmax_up_deg_s": 4.0, "rmax_dn_deg_s": 3.0})
    assert arduplane_pitch_step(_ap_in(), ArduPitchState(), g, DT).desired_rate_deg_s == 4.0
    down = arduplane_pitch_step(_ap_in(stick=-0.5), ArduPitchState(), g, DT)
    # demand -0.5 * 25 = -12.5 deg, e = -14.5 deg, -29 deg/s -> clipped to -3
    assert down.pitch_demand_deg == pytest.approx(-12.5)
    assert down.desired_rate_deg_s == -3.0
    # full-surface clamp: huge gain -> elevator exactly +1
    hot = ArduPitchGains(**{**AP.__dict__, "kp": 100.0})
    assert arduplane_pitch_step(_ap_in(), ArduPitchState(), hot, DT).elevator == 1.0
    # ACRO (locking 0): desired = 0.1 * 180 = 18 deg/s
    acro = arduplane_pitch_step(_ap_in(stick=0.1, mode=ArduPlaneMode.ACRO), ArduPitchState(),
                                AP, DT)
    assert acro.desired_rate_deg_s == pytest.approx(18.0)
    manual = arduplane_pitch_step(_ap_in(stick=-0.3, mode=ArduPlaneMode.MANUAL),
                                  ArduPitchState(), AP, DT)
    assert manual.elevator == pytest.approx(-0.3)


# ------------------------------------------------------------------ PX4
PX = Px4PitchGains(p_tc_s=0.4, rmax_pos_deg_s=60.0, rmax_neg_deg_s=60.0, kp=0.5, ki=0.2,
                   kd=0.02, kff=0.4, imax=0.4, airspd_trim_m_s=20.0, airspd_stall_m_s=10.0,
                   airspd_min_m_s=15.0, airspd_max_m_s=30.0, trim_pitch=0.1, man_p_max_deg=25.0,
                   psp_off_deg=2.0)


def _px_in(stick: float = -0.2, pitch_deg: float = 3.0, q: float = 0.1,
           airspeed: float = 25.0, mode: Px4Mode = Px4Mode.STABILIZED) -> Px4PitchInputs:
    return Px4PitchInputs(mode, stick, math.radians(pitch_deg), 0.0, q, airspeed)


def test_px4_stabilized_by_hand() -> None:
    prev = Px4PitchState(integrator=0.05, q_prev_rad_s=0.09, started=True)
    # theta_sp = 0.2 * 25 + 2 = 7 deg = 0.122173048; e = 4 deg = 0.069813170
    # q_sp = e / 0.4 = 0.174532925 (10 deg/s); err = q_sp - 0.1 = 0.074532925
    # s = 20 / max(25, 10) = 0.8; qdot = (0.1 - 0.09) / 0.02 = 0.5
    # P = 0.5 err = 0.037266463; D = -0.02 * 0.5 = -0.01; FF = 0.4 / 0.8 * q_sp = 0.087266463
    # tau = P + I(0.05) + D + FF = 0.164532925; u = 0.64 tau + 0.1 * 0.64 = 0.169301072
    # I' = 0.05 + (1 - (err / rad(400))^2) * 0.2 * err * 0.02 = 0.050298098
    out = px4_pitch_step(_px_in(), prev, PX, DT)
    assert out.pitch_sp_rad == pytest.approx(0.122173048, rel=1e-8)
    assert out.rate_sp_rad_s == pytest.approx(0.174532925, rel=1e-8)
    assert out.scaling == pytest.approx(0.8)
    assert out.d == pytest.approx(-0.01)
    assert out.ff == pytest.approx(0.087266463, rel=1e-8)
    assert out.elevator == pytest.approx(0.169301072, rel=1e-8)
    assert out.state.integrator == pytest.approx(0.050298098, rel=1e-8)


def test_px4_integrator_limit_and_factor() -> None:
    g = Px4PitchGains(**{**PX.__dict__, "ki": 1000.0})
    prev = Px4PitchState(integrator=0.39, q_prev_rad_s=0.1, started=True)
    # 0.39 + 1000 * 0.99989 * 0.0745329 * 0.02 = 1.88 -> clamped to IMAX 0.4
    assert px4_pitch_step(_px_in(), prev, g, DT).state.integrator == pytest.approx(0.4)
    # rate error of 400 deg/s or more: i_factor 0, the integrator does not move
    # (q_sp = 0.174533; q = -7.0 rad/s gives err = 7.174533 > rad(400) = 6.981317; P and FF
    # off so that the output, 0.64 * 0.1 + 0.064, is far from saturation)
    calm = Px4PitchGains(**{**PX.__dict__, "kp": 0.0, "kff": 0.0})
    big = px4_pitch_step(_px_in(q=-7.0), Px4PitchState(0.1, -7.0, True), calm, DT)
    assert big.elevator == pytest.approx(0.128)
    assert big.state.integrator == pytest.approx(0.1)
    # just inside: q = -6.0, err = 6.174533, k = 1 - (6.174533/6.981317)^2 = 0.217772;
    # I = 0.1 + 0.217772 * 0.2 * 6.174533 * 0.02 = 0.105379
    inside = px4_pitch_step(_px_in(q=-6.0), Px4PitchState(0.1, -6.0, True), calm, DT)
    assert inside.state.integrator == pytest.approx(0.105379, rel=1e-5)


def test_px4_rate_limits_scaling_trim_manual() -> None:
    # stick full forward: theta_sp = -25 + 2 = -23 deg, e = -26 deg -> -65 deg/s -> -60 deg/s
    down = px4_pitch_step(_px_in(stick=1.0), Px4PitchState(), PX, DT)
    assert down.rate_sp_rad_s == pytest.approx(math.radians(-60.0))
    # scaling: below stall s = 20 / 10 = 2; disabled: 1
    assert airspeed_scaling(5.0, PX) == pytest.approx(2.0)
    assert airspeed_scaling(5.0, Px4PitchGains(scale_en=False)) == 1.0
    # DTRIM: VMIN -0.1 at FW_AIRSPD_MIN 15, 0 at TRIM 20; at 17.5 m/s: -0.05
    # plus TRIM_PITCH 0.1 * (20/17.5)^2 = 0.130612
    g = Px4PitchGains(**{**PX.__dict__, "dtrim_p_vmin": -0.1, "dtrim_p_vmax": 0.2})
    assert pitch_trim(17.5, 20.0 / 17.5, g) == pytest.approx(0.130612 - 0.05, rel=1e-5)
    # above trim: VMAX 0.2 at MAX 30; at 25: +0.1; TRIM_PITCH 0.1 * 0.64 = 0.064
    assert pitch_trim(25.0, 0.8, g) == pytest.approx(0.164)
    # MANUAL: u = -stick * FW_MAN_P_SC + TRIM_PITCH s^2 = 0.3 + 0.064
    man = px4_pitch_step(_px_in(stick=-0.3, mode=Px4Mode.MANUAL), Px4PitchState(), PX, DT)
    assert man.elevator == pytest.approx(0.364)
    # no q_dot on the first update
    assert px4_pitch_step(_px_in(), Px4PitchState(), PX, DT).d == 0.0


# ------------------------------------------------------------------ linear models
def test_linear_models_match_the_loops_off_saturation() -> None:
    rng = np.random.default_rng(3)
    g = ArduPitchGains(kp=0.2, ki=0.3, kd=0.01, kff=0.5, scaling_speed_m_s=24.0,
                       airspeed_min_m_s=12.0, airspeed_max_m_s=32.0, pitch_lim_max_deg=25.0,
                       pitch_lim_min_deg=-25.0)
    lin = arduplane_fbwa_model(g, 24.0, DT)
    st, x = ArduPitchState(reset=False), np.zeros(4)
    for _ in range(30):
        u = rng.normal(0.0, 0.02, 3)
        out = arduplane_pitch_step(ArduPitchInputs(ArduPlaneMode.FBWA,
                                                   math.degrees(u[0]) / 25.0, u[1], 0.0, u[2],
                                                   24.0), st, g, DT)
        y = float((lin.c @ x + lin.d @ u)[0])
        assert y == pytest.approx(out.elevator, abs=1e-9)
        st, x = out.state, lin.a @ x + lin.b @ u
    pg = Px4PitchGains(kp=0.5, ki=0.3, kd=0.02, kff=0.4, airspd_trim_m_s=24.0)
    plin = px4_stabilized_model(pg, 24.0, DT)
    pst, px = Px4PitchState(started=True), np.zeros(2)
    for _ in range(30):
        u = rng.normal(0.0, 0.002, 3)
        pout = px4_pitch_step(Px4PitchInputs(Px4Mode.STABILIZED,
                                             -math.degrees(u[0]) / pg.man_p_max_deg, u[1], 0.0,
                                             u[2], 24.0), pst, pg, DT)
        y = float((plin.c @ px + plin.d @ u)[0])  # i_factor (1 - (e/400 deg/s)^2) is the
        assert y == pytest.approx(pout.elevator, rel=1e-5)  # only nonlinearity left
        pst, px = pout.state, plin.a @ px + plin.b @ u
