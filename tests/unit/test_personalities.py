"""The personalities in the in-process simulation: selection, parameter values, trim hold,
the linkage, maneuvers and the linear models."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec
from groundtune.errors import ScenarioError
from sitl_bridge.config import SimConfig
from sitl_bridge.personalities import get_personality, make_autopilot
from sitl_bridge.personalities.arduplane import ArduPlanePitch
from sitl_bridge.personalities.px4 import Px4Pitch
from sitl_bridge.sim import Simulation, fly_maneuver


def _quiet(autopilot: str, **kw: object) -> SimConfig:
    return SimConfig(autopilot=autopilot, noise_scale=0.0, safety_pilot=False, **kw)  # type: ignore[arg-type]


def test_selection_and_bad_names() -> None:
    assert Simulation(SimConfig()).autopilot is None  # the SAS stays the default
    assert Simulation(_quiet("px4")).autopilot is not None
    with pytest.raises(ScenarioError, match="valid: sas, arduplane, px4"):
        SimConfig(autopilot="betaflight")
    with pytest.raises(ScenarioError, match="unknown autopilot"):
        get_personality("inav")
    with pytest.raises(ScenarioError, match="valid: MANUAL, ACRO, FBWA"):
        Simulation(_quiet("arduplane", autopilot_mode="AUTO"))
    with pytest.raises(ScenarioError, match="unknown parameter"):
        Simulation(_quiet("px4"), autopilot_params={"PTCH_RATE_P": 0.1})
    with pytest.raises(ScenarioError, match="need autopilot"):
        SimConfig(autopilot_params=(("PTCH_RATE_P", 0.1),))


def test_parameter_values_reach_the_loop() -> None:
    sim = Simulation(_quiet("arduplane", autopilot_params=(("PTCH_RATE_P", 0.3),)),
                     autopilot_params={"PTCH2SRV_TCONST": 0.7})
    assert sim.autopilot_values["PTCH_RATE_P"] == 0.3
    assert sim.autopilot is not None and sim.autopilot.gains.tconst_s == 0.7  # type: ignore[attr-defined]
    sim.set_autopilot_params({"PTCH_RATE_D": 0.02})
    assert sim.autopilot.gains.kd == 0.02  # type: ignore[attr-defined]
    sas = Simulation(SimConfig(noise_scale=0.0), autopilot_params={"SAS_KQ": 0.05})
    assert sas.gains == (0.0, 0.05)
    with pytest.raises(ScenarioError, match="SAS_KALPHA, SAS_KQ"):
        sas.set_autopilot_params({"FW_PR_P": 1.0})


@pytest.mark.parametrize("autopilot", ["arduplane", "px4"])
def test_trimmed_start_holds(autopilot: str) -> None:
    sim = Simulation(_quiet(autopilot))
    theta0 = sim.state[7]
    sim.advance(5.0)
    x = sim.state
    assert abs(math.degrees(x[7] - theta0)) < 0.1
    assert abs(x[4]) < 1e-3
    assert abs(math.degrees(x[12] - sim.trim.delta_trim_rad)) < 0.05


def test_arduplane_linkage_by_hand() -> None:
    ap = make_autopilot("arduplane", math.radians(-3.74), 0.02)
    assert isinstance(ap, ArduPlanePitch)
    # SERVO2 1100/1500/1900: norm 0.5 -> 1500 + 0.5 * 400 = 1700 us; -0.5 -> 1300 us
    assert ap.pwm_of_norm(0.5) == pytest.approx(1700.0)
    assert ap.pwm_of_norm(-0.5) == pytest.approx(1300.0)
    # the trim integrator: -3.74 deg is 1500 + 3.74/25 * 400 = 1559.84 us -> norm 0.1496
    # -> I0 = rad(0.1496 * 45) = 0.117496 (the output that holds the trim elevator)
    assert ap.state.integrator == pytest.approx(0.117496, rel=1e-4)
    ap.set_params({"SERVO2_TRIM": 1560})
    assert ap.pwm_of_norm(0.5) == pytest.approx(1560.0 + 0.5 * 340.0)
    assert ap.pwm_of_norm(-0.5) == pytest.approx(1560.0 - 0.5 * 460.0)
    ap.set_params({"SERVO2_REVERSED": 1})
    assert ap.pwm_of_norm(0.5) == pytest.approx(1560.0 - 0.5 * 460.0)
    # the stick: eta = -2.5 deg is 0.1 of full pull; RC2_DZ 30 us of 400 takes 0.075:
    # (0.1 - 0.075) / 0.925 = 0.027027
    assert ap.stick_norm(math.radians(-2.5)) == pytest.approx(0.1)
    ap.set_params({"RC2_DZ": 30})
    assert ap.stick_norm(math.radians(-2.5)) == pytest.approx(0.027027, rel=1e-4)


def test_px4_linkage_by_hand() -> None:
    ap = make_autopilot("px4", math.radians(-3.75), 0.02)
    assert isinstance(ap, Px4Pitch)
    # u = +0.15 (trim, nose up): PWM 1500 + 0.15 * 500 = 1575 -> elevator -0.15 * 25 = -3.75 deg
    assert ap.pwm_of_u(0.15) == pytest.approx(1575.0)
    # the trim elevator is exactly TRIM_PITCH 0.15 at s = 1 (FW_AIRSPD_TRIM): integrator 0
    assert ap.state.integrator == pytest.approx(0.0, abs=1e-12)
    assert ap.stick_pitch(math.radians(5.0)) == pytest.approx(0.2)


@pytest.mark.parametrize("autopilot", ["arduplane", "px4"])
def test_maneuver_moves_the_elevator_and_the_attitude(autopilot: str) -> None:
    sim = Simulation(_quiet(autopilot))
    spec = ExcitationSpec(shape="doublet", amplitude_rad=math.radians(2.0), duration_s=2.0)
    rec = fly_maneuver(sim, spec, lead_s=0.5, tail_s=1.0)
    assert np.ptp(rec.eta_rad) == pytest.approx(math.radians(4.0), rel=0.05)
    assert np.ptp(np.degrees(rec.delta_rad)) > 1.0
    assert np.ptp(np.degrees(rec.q_rad_s)) > 2.0


@pytest.mark.parametrize("autopilot", ["arduplane", "px4"])
def test_personality_linear_model_scales_to_the_elevator(autopilot: str) -> None:
    sim = Simulation(_quiet(autopilot))
    assert sim.autopilot is not None
    model = sim.autopilot.linear_model(sim.trim.airspeed_m_s, sim.trim.altitude_m)
    assert model.a.shape[0] == model.b.shape[0] and model.b.shape[1] == 3
    # a nose-up pitch command asks for trailing edge up: negative elevator command
    assert model.d[0, 0] < 0.0
    # the loop closes on theta and q with the opposite sign
    assert model.d[0, 1] > 0.0


def test_scenario_selects_the_personality_by_profile(tmp_path: Path) -> None:
    from sitl_bridge.scenario_sim import load_sim_setup

    text = (Path(__file__).parents[2] / "scenarios" / "paper_baseline.toml").read_text()
    text = (text.replace('profile = "sitl"', 'profile = "ardupilot_plane"')
            .replace("[gains.SAS_KALPHA]", "[gains.PTCH_RATE_P]")
            .replace("[gains.SAS_KQ]", "[gains.PTCH2SRV_TCONST]"))
    path = tmp_path / "ap.toml"
    path.write_text(text)
    config, _ = load_sim_setup(path)
    assert isinstance(config, SimConfig) and config.autopilot == "arduplane"
    assert dict(config.autopilot_params) == {"PTCH_RATE_P": 0.0, "PTCH2SRV_TCONST": 0.0}
    forced, _ = load_sim_setup(path, "px4", "MANUAL")
    assert isinstance(forced, SimConfig)
    assert (forced.autopilot, forced.autopilot_mode, forced.autopilot_params) == (
        "px4", "MANUAL", ())
    paper, _ = load_sim_setup(Path(__file__).parents[2] / "scenarios" / "paper_baseline.toml")
    assert isinstance(paper, SimConfig) and paper.autopilot == "sas"


def test_second_order_fit_recovers_a_known_system() -> None:
    from sitl_bridge.personalities.response import ThetaResponse, fit_second_order

    f = np.arange(2, 41) / 20.0
    s = 2j * np.pi * f
    h = 6.0**2 * np.exp(-0.04 * s) / (s**2 + 2 * 0.65 * 6.0 * s + 6.0**2)
    fit = fit_second_order(ThetaResponse(f, h))
    assert (fit.zeta, fit.omega_n_rad_s, fit.tau_s) == pytest.approx((0.65, 6.0, 0.04), rel=1e-4)
    assert fit.mismatch < 1e-6


def test_measured_theta_response_moves_with_the_gains() -> None:
    from sitl_bridge.personalities.response import fit_second_order, measure_theta_response

    slow = fit_second_order(measure_theta_response("arduplane", {"PTCH2SRV_TCONST": 0.7},
                                                   period_s=10.0, periods=2))
    fast = fit_second_order(measure_theta_response("arduplane", {"PTCH2SRV_TCONST": 0.35},
                                                   period_s=10.0, periods=2))
    assert fast.omega_n_rad_s > slow.omega_n_rad_s and fast.zeta < slow.zeta


# PX4's airspeed scaling (TRIM_PITCH s^2 and the s^2 gain change with the phugoid's speed) is
# not in the linear controller model: 2-4 % on omega_n with it on (measured), < 1 % off
@pytest.mark.parametrize(("autopilot", "params", "rel"), [
    ("arduplane", {}, 0.02), ("px4", {"FW_PR_P": 0.15, "FW_ARSP_SCALE_EN": 0}, 0.02),
    ("px4", {"FW_PR_P": 0.15}, 0.06)])
def test_linear_loop_matches_the_nonlinear_response(autopilot: str, params: dict[str, float],
                                                    rel: float) -> None:
    from sitl_bridge.personalities.response import (
        fit_second_order,
        linear_theta_response,
        measure_theta_response,
    )

    lin = fit_second_order(linear_theta_response(autopilot, params))
    non = fit_second_order(measure_theta_response(autopilot, params))
    assert lin.zeta == pytest.approx(non.zeta, rel=rel)
    assert lin.omega_n_rad_s == pytest.approx(non.omega_n_rad_s, rel=rel)
    assert lin.tau_s == pytest.approx(non.tau_s, abs=0.01)


def test_the_truth_sets_named_personality_gains() -> None:
    from sitl_bridge.truth.measured import set_named_gains

    sim = Simulation(_quiet("px4"))
    set_named_gains(sim, {"FW_PR_P": 0.12, "FW_P_TC": 0.5})
    assert (sim.autopilot_values["FW_PR_P"], sim.autopilot_values["FW_P_TC"]) == (0.12, 0.5)
    with pytest.raises(ScenarioError, match="unknown parameter"):
        set_named_gains(sim, {"PTCH_RATE_P": 0.1})
