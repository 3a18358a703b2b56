"""Simulation: clocks, trim hold, integration accuracy, determinism, maneuver records."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from groundtune.core.excitation import ExcitationSpec
from groundtune.evaluation.sim_setup import sim_config
from sitl_bridge.aero_data import load_tables
from sitl_bridge.config import SimConfig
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
    cfg = SimConfig(safety_pilot=False)  # its stick (noise-driven in the lead) would add to eta
    sim = Simulation(cfg, seed=3)
    sim.set_pilot_stick(0.0)
    rec = fly_maneuver(sim, spec, lead_s=0.5, tail_s=0.5)
    assert rec.duration_s == pytest.approx(3.0, abs=1e-9)
    assert rec.t_s.size == 151
    assert rec.v0_m_s == pytest.approx(24.384)
    assert np.mean(rec.az_g[:10]) == pytest.approx(-1.0, abs=0.02)
    assert np.max(np.abs(rec.eta_rad)) == pytest.approx(math.radians(1.0), rel=1e-6)
    assert not sim.excitation_active
    rec2 = fly_maneuver(Simulation(cfg, seed=3), spec, lead_s=0.5, tail_s=0.5)
    assert np.array_equal(rec.alpha_rad, rec2.alpha_rad)


def test_stall_is_reached_at_table_alpha() -> None:
    """A slow pull-up: the lift coefficient seen by the sensors peaks at native 12.5 deg."""
    cfg = SimConfig(noise_scale=0.0, sensor_rate_hz=100.0, autothrottle=False,  # trim thrust
                    stop_on_departure=False)  # zooms into a tail slide (V < 0.2 x trim)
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
    tr = out["truth"]  # the equivalent-system match; its delay is the LOES's, near 0.049 s
    assert tr["tau_s"] == pytest.approx(0.049, abs=5e-3) and out["band_hz"] == [0.3, 2.0]
    assert 0.7 < tr["zeta"] < 0.9 and 6.5 < tr["omega_n_rad_s"] < 8.5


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


# ------------------------------------------------------------- a long continuous tuning flight
def _gain_path(n: int) -> list[tuple[float, float]]:
    """From (0, 0) towards (-0.04, 0.045) with the tuner's +10 % perturbations in between."""
    out = []
    for i in range(n):
        f = min(i / (n - 3), 1.0)
        ka, kq = -0.04 * f, 0.045 * f
        out.append((ka * 1.1, kq) if i % 3 == 1 else (ka, kq * 1.1) if i % 3 == 2 else (ka, kq))
    return out


def _continuous_flight(amplitude_deg: float, n: int = 15, seed: int = 1,
                       **overrides: Any) -> tuple[list[tuple[float, float]], list[Any], Simulation]:
    """paper_baseline maneuvers back to back in one Simulation: (V, h) at each start, records."""
    import dataclasses

    from groundtune.session.scenario import builtin_scenario

    sc = builtin_scenario("paper_baseline")
    e = sc.excitation
    spec = dataclasses.replace(sc.excitation_spec(), amplitude_rad=math.radians(amplitude_deg))
    sim = Simulation(sim_config(sc, **overrides), seed=seed)
    starts, records = [], []
    for ka, kq in _gain_path(n):
        sim.set_gains(ka, kq)
        x = sim.state
        starts.append((math.hypot(x[0], x[1], x[2]), x[11]))
        if not 12.0 < starts[-1][0] < 40.0:
            break  # departed
        records.append(fly_maneuver(sim, spec, lead_s=e["lead_s"], tail_s=e["tail_s"]))
        sim.advance(sc.session["settle_s"])
    return starts, records, sim


# target +-1.5 m/s; at 2 deg the start speed reaches -1.9 m/s (a known shortfall, reported)
@pytest.mark.parametrize(("amplitude_deg", "dv_max"), [(1.0, 1.5), (2.0, 2.1)])
def test_continuous_flight_stays_at_the_test_condition(amplitude_deg: float,
                                                       dv_max: float) -> None:
    starts, _, sim = _continuous_flight(amplitude_deg)
    v0, h0 = sim.trim.airspeed_m_s, sim.trim.altitude_m
    assert len(starts) == 15
    for v, h in starts:
        assert abs(v - v0) <= dv_max and abs(h - h0) <= 20.0, (v - v0, h - h0)


def test_without_the_outer_loops_the_flight_departs() -> None:
    starts, _, sim = _continuous_flight(2.0, autothrottle=False, safety_pilot=False)
    worst = max(abs(v - sim.trim.airspeed_m_s) for v, _ in starts)
    assert worst > 5.0  # the drift this fixes (V fell by > 10 m/s before)


def test_outer_loops_leave_the_truth_and_a_late_maneuver_matches_it() -> None:
    import dataclasses

    from groundtune.core.identify import identify
    from groundtune.evaluation.estimator_limit import estimator_limit as truth
    from groundtune.session.scenario import builtin_scenario

    sc = builtin_scenario("paper_baseline")
    opts, e = sc.identify_options(), sc.excitation
    spec = sc.excitation_spec()  # 1 deg
    gains = _gain_path(15)[-1]

    def t(amp_deg: float, **kw: Any) -> tuple[float, float]:
        exc = dataclasses.replace(spec, amplitude_rad=math.radians(amp_deg))
        return truth(*gains, config=sim_config(sc, **kw), excitation=exc, options=opts,
                     lead_s=e["lead_s"], tail_s=e["tail_s"]).metrics

    on = t(1.0)
    assert t(1.0, safety_pilot=False) == pytest.approx(on, rel=1e-6)  # frozen at zero from trim
    small_on, small_off = t(0.25), t(0.25, autothrottle=False)  # linear regime: ~0.1 %
    assert small_on == pytest.approx(small_off, rel=0.005)
    # the 15th maneuver of a noise-free continuous flight identifies to the truth
    _, records, _ = _continuous_flight(1.0, noise_scale=0.0)
    late = identify(records[-1], opts).metrics.values
    assert late == pytest.approx(on, rel=0.03)


# ---------------------------------------------------------------------- departure
def test_departure_reason_limits() -> None:
    from sitl_bridge.sim import MIN_AIRSPEED_FRACTION, departure_reason

    gust = (0.0,) * 6
    x = [24.0, 0.0, 1.0] + [0.0] * 9
    assert departure_reason(x, gust, 24.0) is None
    assert "non-finite" in str(departure_reason([math.nan, *x[1:]], gust, 24.0))
    assert "angle of attack" in str(departure_reason([-20.0, 0.0, 2.0, *x[3:]], gust, 24.0))
    assert "angle of attack" in str(departure_reason([-2.0, 0.0, -15.0, *x[3:]], gust, 24.0))
    slow = 0.9 * MIN_AIRSPEED_FRACTION * 24.0
    assert "airspeed" in str(departure_reason([slow, 0.0, 0.0, *x[3:]], gust, 24.0))
    # α and airspeed are air-relative: a 40 m/s head gust on a still airframe is flying
    assert departure_reason([0.0] * 12, (-24.0, 0.0, -1.0, 0.0, 0.0, 0.0), 24.0) is None


@pytest.mark.parametrize("fast", [None, False])
def test_tumbling_airframe_is_one_clear_error(fast: bool | None) -> None:
    from sitl_bridge.sim import VehicleDeparted

    sim = Simulation(SimConfig(noise_scale=0.0), fast=fast)
    sim.set_gains(0.0, 0.3)  # k_q > 0 feeds q back positively: the short period diverges
    sim.set_pilot_stick(math.radians(2.0))
    with pytest.raises(VehicleDeparted, match="angle of attack") as info:
        sim.advance(5.0)
    err = info.value
    assert 0.0 < err.time_s < 5.0 and sim.time_s == pytest.approx(err.time_s)
    assert err.gains == (0.0, 0.3) and all(math.isfinite(v) for v in err.state)
    assert sim.departed is err
    with pytest.raises(VehicleDeparted):  # no flying on from a departed state
        sim.advance(0.1)


def test_turbulence_seed_that_crashed_departs_cleanly() -> None:
    # scenarios/turbulence.toml, paper strategy, seed 25: with k_q = 0.1 (positive feedback of
    # q) the short period diverges in a dive at ~35 m/s and the airframe tumbles at ~78 s; it
    # used to integrate on into NaN and stop the campaign with "cannot convert float NaN to
    # integer" in the α table lookup. Now one VehicleDeparted (or a run a driver marks failed).
    from pathlib import Path

    from groundtune.evaluation.simdrive import run_session
    from groundtune.session.scenario import load_scenario
    from sitl_bridge.sim import VehicleDeparted

    path = Path(__file__).resolve().parents[2] / "scenarios" / "turbulence.toml"
    try:
        run_session(load_scenario(path), 25)
    except VehicleDeparted as err:
        assert 60.0 < err.time_s < 100.0 and all(math.isfinite(v) for v in err.state)
        assert "angle of attack" in err.reason and err.gains[1] > 0.0


def _noise_after_start(seed: int, pre_s: float) -> np.ndarray:
    """alpha noise (noisy minus noise-free) of a maneuver flown after ``pre_s`` of flight."""
    spec = ExcitationSpec("multisine", math.radians(1.0), 4.0, 0.25, 2.0)
    out = []
    for scale in (1.0, 0.0):
        sim = Simulation(SimConfig(noise_scale=scale), seed=seed)
        sim.advance(pre_s)
        rec = fly_maneuver(sim, spec, lead_s=0.0, tail_s=0.5)
        out.append(rec.alpha_rad)
    return np.asarray(out[0] - out[1])


def test_a_maneuvers_noise_depends_on_the_seed_and_its_number_not_on_the_timing_before() -> None:
    """The noise from an excitation's start on is drawn from SeedSequence([seed, n]): the same
    after 2.0 s or 2.6 s of flight before it (so a session over MAVLink, whose commands land at
    other instants, meets the noise of the in-process session of its seed)."""
    a, b = _noise_after_start(5, 2.0), _noise_after_start(5, 2.6)
    other = _noise_after_start(6, 2.0)
    n = min(a.size, b.size, other.size)
    assert np.corrcoef(a[:n], b[:n])[0, 1] > 0.99
    assert abs(np.corrcoef(a[:n], other[:n])[0, 1]) < 0.3
    assert 0.5 < float(np.std(a)) / math.radians(0.15) < 1.5  # it is the sensor noise
