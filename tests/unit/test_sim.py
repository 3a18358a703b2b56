"""Simulation: clocks, trim hold, integration accuracy, determinism, maneuver records."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from groundtune.core.excitation import ExcitationSpec
from sitl_bridge.config import SimConfig
from sitl_bridge.model.aerodynamics import load_tables
from sitl_bridge.sim import Simulation, fly_maneuver


def test_clock_and_sample_grid() -> None:
    sim = Simulation(SimConfig(noise_scale=0.0))
    sim.start_recording()
    sim.advance(0.3)
    sim.advance(0.7)
    s = sim.stop_recording()
    assert sim.time_s == pytest.approx(1.0, abs=1e-12)
    assert len(s) == 51  # 0, 0.02, ..., 1.0
    assert np.allclose(np.diff([x.t_s for x in s]), 0.02, atol=1e-9)


def test_trim_is_held_without_input() -> None:
    sim = Simulation(SimConfig(noise_scale=0.0))
    sim.advance(5.0)
    x = sim.state
    trim = sim.trim.state
    assert x[0] == pytest.approx(trim[0], abs=1e-6)
    assert x[2] == pytest.approx(trim[2], abs=1e-6)
    assert x[4] == pytest.approx(0.0, abs=1e-7)
    assert x[11] == pytest.approx(trim[11], abs=1e-5)


def _response(rate_hz: float) -> np.ndarray:
    sim = Simulation(SimConfig(noise_scale=0.0, integration_rate_hz=rate_hz))
    t = np.linspace(0.0, 1.0, 401)
    sim.start_input(t, math.radians(2.0) * np.sin(2 * math.pi * 1.3 * t))
    sim.advance(2.0)
    return np.array(sim.state)


def test_rk4_converges_with_step() -> None:
    coarse, fine, finest = _response(200.0), _response(400.0), _response(1600.0)
    e_coarse = np.abs(coarse - finest)[[2, 4, 7]].max()
    e_fine = np.abs(fine - finest)[[2, 4, 7]].max()
    assert e_fine < 1e-6
    assert e_fine < e_coarse / 8.0  # fourth order: 16x; allow margin


def test_set_gains_changes_response_and_validates() -> None:
    def q_peak(k_q: float) -> float:
        sim = Simulation(SimConfig(noise_scale=0.0))
        sim.set_gains(0.0, k_q)
        assert sim.gains == (0.0, k_q)
        sim.start_input(np.array([0.0, 0.2, 0.21, 5.0]), np.array([0.0, 0.0, 0.01, 0.01]))
        sim.start_recording()
        sim.advance(1.5)
        return float(np.max(np.abs([s.q_rad_s for s in sim.stop_recording()])))

    # positive k_q reduces pitch damping with this sign convention (delta = ... - k_q q)
    assert q_peak(0.03) > q_peak(0.0) > q_peak(-0.03)
    with pytest.raises(ValueError, match="finite"):
        Simulation().set_gains(math.nan, 0.0)


def test_fly_maneuver_record() -> None:
    spec = ExcitationSpec("doublet", math.radians(1.0), 2.0)
    sim = Simulation(seed=3)
    sim.set_pilot_stick(0.0)
    rec = fly_maneuver(sim, spec, lead_s=0.5, tail_s=0.5)
    assert rec.duration_s == pytest.approx(3.0, abs=1e-9)
    assert rec.t_s.size == 151
    assert rec.v0_m_s == pytest.approx(24.384)
    assert np.mean(rec.az_g[:10]) == pytest.approx(-1.0, abs=0.02)
    assert np.max(np.abs(rec.eta_rad)) == pytest.approx(math.radians(1.0), rel=1e-6)
    assert not sim.excitation_active
    rec2 = fly_maneuver(Simulation(seed=3), spec, lead_s=0.5, tail_s=0.5)
    assert np.array_equal(rec.alpha_rad, rec2.alpha_rad)


def test_stall_is_reached_at_table_alpha() -> None:
    """A slow pull-up: the lift coefficient seen by the sensors peaks at native 12.5 deg."""
    cfg = SimConfig(noise_scale=0.0, sensor_rate_hz=100.0)
    sim = Simulation(cfg)
    t = np.linspace(0.0, 6.0, 601)
    sim.start_input(t, -math.radians(22.0) * t / 6.0)
    sim.start_recording()
    sim.advance(6.0)
    s = sim.stop_recording()
    alpha = np.array([x.alpha_rad for x in s])
    qbar_s = 0.5 * 1.1896 * np.array([x.airspeed_m_s for x in s]) ** 2 * 0.769237171
    weight = 7.439 * 9.80665
    x_aero = np.array([x.ax_g for x in s]) * weight - sim.trim.thrust_n
    z_aero = np.array([x.az_g for x in s]) * weight
    cl = (x_aero * np.sin(alpha) - z_aero * np.cos(alpha)) / qbar_s  # lift coefficient
    # remove the elevator's lift increment, read from the source tables (J = 0.7)
    t = load_tables()
    ele = RegularGridInterpolator((t["dC3_ele__alpha"], t["dC3_ele__ele"]),
                                  t["dC3_ele__data"][:, :, 2, 1], bounds_error=False,
                                  fill_value=None)
    delta_deg = np.degrees([x.delta_rad for x in s])
    cl_clean = cl - ele(np.column_stack([np.degrees(alpha), delta_deg]))
    first_pass = np.arange(alpha.size) < int(np.argmax(alpha > math.radians(16.0)))
    i = int(np.argmax(np.where(first_pass, cl_clean, -np.inf)))
    assert math.degrees(alpha[i]) == pytest.approx(12.5, abs=0.5)
    assert np.max(alpha) > math.radians(16.0)  # flown through the stall


@pytest.mark.parametrize("turbulence", [0.0, 2.0])
def test_compiled_and_pure_paths_agree(turbulence: float) -> None:
    pytest.importorskip("numba")
    spec = ExcitationSpec("3211", math.radians(1.0), 3.0)
    cfg = SimConfig(k_alpha=-0.04, k_q=0.05, turbulence_w20_m_s=turbulence)
    fast = fly_maneuver(Simulation(cfg, seed=2, fast=True), spec, lead_s=0.2, tail_s=0.2)
    pure = fly_maneuver(Simulation(cfg, seed=2, fast=False), spec, lead_s=0.2, tail_s=0.2)
    for name in ("alpha_rad", "q_rad_s", "az_g", "eta_rad", "delta_rad"):
        assert np.allclose(getattr(fast, name), getattr(pure, name), rtol=0, atol=1e-9), name


def test_cli_trim_json(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from sitl_bridge.cli import main

    assert main(["trim", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 2.0 <= out["alpha_deg"] <= 2.8
    assert out["modes"]["short_period"]["zeta"] == pytest.approx(0.80, abs=0.01)
    assert out["modes"]["short_period"]["omega_n_rad_s"] == pytest.approx(7.30, abs=0.05)


def test_cli_truth_json(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from sitl_bridge.cli import main

    assert main(["truth", "--gains", "0", "0", "--band", "0.3", "2.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tau_s"] == pytest.approx(0.049, abs=2e-3)
    assert 0.7 < out["zeta"] < 0.9 and 6.5 < out["omega_n_rad_s"] < 8.5


def test_pure_fallback_without_numba() -> None:
    import subprocess
    import sys

    code = ("import sys; sys.modules['numba'] = None\n"
            "from sitl_bridge.model._jit import HAVE_NUMBA\n"
            "from sitl_bridge.sim import Simulation\n"
            "s = Simulation(); s.advance(0.5)\n"
            "print(HAVE_NUMBA, s._fast is None, round(s.time_s, 6))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True", "0.5"]
